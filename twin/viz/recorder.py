"""`Recorder`: owns one `rerun.RecordingStream` and the `.rrd` file it writes, atomically.

The stream records into ``<path>.tmp`` (e.g. ``episode.rrd.tmp``) from the first logged byte on.
`Recorder.close` flushes the stream, finalises the file (footer with the chunk manifest) and
renames it onto ``path`` with `os.replace`, which is atomic on one file system: a reader sees
either the previous file or the complete new one, never a partial recording. Leaving the
``with`` block through an exception calls `Recorder.abort` instead, which deletes the temp file
and leaves ``path`` (and whatever was there before) untouched.

The global Rerun recording is never used; pass ``recorder.stream`` to the loggers.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from pathlib import Path
from types import TracebackType

import rerun as rr
import rerun.blueprint as rrb

from twin.errors import UsageError
from twin.viz.stream_io import flush_or_fail, release

DEFAULT_APPLICATION_ID = "clutternav_twin"


class Recorder:
    """Context manager around a file-backed `rr.RecordingStream`.

    ``path`` must end in ``.rrd``; missing parent folders are created. ``blueprint`` (e.g. from
    `side_by_side_blueprint`) becomes the default layout stored in the file.

    Usage::

        with Recorder("runs/ep0.rrd", blueprint=side_by_side_blueprint(["twin"])) as rec:
            logger = MujocoLogger(rec.stream, model, root="twin")
            ...
        # runs/ep0.rrd exists now, complete.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        application_id: str = DEFAULT_APPLICATION_ID,
        recording_id: str | None = None,
        blueprint: rrb.Blueprint | None = None,
    ) -> None:
        self.path = Path(path)
        if self.path.suffix != ".rrd":
            raise UsageError(f"recording path must end in .rrd, got {str(path)!r}")
        if self.path.exists() and self.path.is_dir():
            raise UsageError(f"recording path {str(path)!r} is a folder; give a file name *.rrd")
        self.tmp_path = self.path.with_name(self.path.name + ".tmp")
        self.application_id = application_id
        self.recording_id = recording_id if recording_id is not None else str(uuid.uuid4())
        self.blueprint = blueprint
        self._stream: rr.RecordingStream | None = None

    @property
    def stream(self) -> rr.RecordingStream:
        """The open stream; `UsageError` before `open` or after `close` / `abort`."""
        if self._stream is None:
            raise UsageError("the Recorder is not open; use it as `with Recorder(path) as rec:`")
        return self._stream

    @property
    def is_open(self) -> bool:
        return self._stream is not None

    def open(self) -> rr.RecordingStream:
        """Create the stream and start writing ``<path>.tmp``. Returns the stream."""
        if self._stream is not None:
            raise UsageError(f"Recorder for {str(self.path)!r} is already open")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        stream = rr.RecordingStream(self.application_id, recording_id=self.recording_id)
        try:
            stream.save(self.tmp_path, default_blueprint=self.blueprint)
        except RuntimeError as exc:  # rerun raises RuntimeError when the file cannot be created
            stream.disconnect()
            raise UsageError(f"cannot write recording {str(self.path)!r}: {exc}") from exc
        self._stream = stream
        return stream

    def close(self) -> Path:
        """Flush, finalise and rename the temp file onto ``path``. Returns ``path``."""
        stream = self.stream
        self._stream = None
        try:
            flush_or_fail(stream, self.tmp_path, self.path)  # bounded: a full disk fails, never hangs
            stream.disconnect()  # closes the file sink and writes the footer
            os.replace(self.tmp_path, self.path)
        except BaseException:
            self.tmp_path.unlink(missing_ok=True)
            raise
        return self.path

    def abort(self) -> None:
        """Stop recording and delete the temp file; ``path`` is left as it was."""
        stream, self._stream = self._stream, None
        if stream is not None:
            release(stream, self.tmp_path)  # never blocks on a writer a full disk has stopped

    def __enter__(self) -> Recorder:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def __del__(self) -> None:
        # A Recorder dropped without close(): do not leave a stray temp file behind.
        if getattr(self, "_stream", None) is not None:
            with contextlib.suppress(Exception):
                self.abort()
