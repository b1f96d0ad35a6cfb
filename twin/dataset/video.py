"""MP4 for the dataset's colour frames: H.264 (yuv420p) with PyAV, one file holding many
episodes one after another (LeRobot v3: an episode is the span ``from_timestamp`` ..
``to_timestamp`` of its file).

Frame k of the file is shown at ``k / fps`` s; the encoder is told the same time base, so a
frame's presentation time is exact and decoding the span of an episode returns its frames in
order. H.264 is lossy: a decoded frame differs from the rendered one by a few grey levels
(`tests/test_dataset.py` bounds it); the depth frames are stored losslessly in the Parquet.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from twin.errors import DataError

CODEC = "libx264"
PIX_FMT = "yuv420p"


def write_mp4(path: Path, frames: np.ndarray, fps: int, crf: int = 18) -> None:
    """Encode ``frames`` (K, H, W, 3) uint8 (H and W even) at ``fps`` into ``path``."""
    import av

    k, h, w, _ = frames.shape
    if h % 2 or w % 2:
        raise DataError(f"video frames must have an even height and width for {PIX_FMT}, got {h}×{w}")
    with av.open(str(path), mode="w", format="mp4") as box:
        stream: Any = box.add_stream(CODEC, rate=fps)
        stream.width, stream.height, stream.pix_fmt = w, h, PIX_FMT
        stream.time_base = Fraction(1, fps)
        stream.options = {"crf": str(crf), "preset": "medium", "g": "2", "bf": "0"}
        for i in range(k):
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(frames[i]), format="rgb24")
            frame.pts = i
            for packet in stream.encode(frame):
                box.mux(packet)
        for packet in stream.encode():
            box.mux(packet)


def read_mp4(path: Path, start: int = 0, count: int | None = None) -> np.ndarray:
    """Frames ``start`` .. ``start + count`` of ``path`` as (count, H, W, 3) uint8 (all: ``count``
    None). A file that is missing or not a video is a `DataError` naming it."""
    import av

    if not path.is_file():
        raise DataError(f"{path}: the video is missing")
    out = []
    try:
        with av.open(str(path)) as box:
            for idx, frame in enumerate(box.decode(box.streams.video[0])):  # in presentation order (no B-frames)
                if idx < start:
                    continue
                if count is not None and idx >= start + count:
                    break
                out.append(frame.to_ndarray(format="rgb24"))
    except av.error.FFmpegError as exc:  # type: ignore[attr-defined]
        raise DataError(f"{path}: not a readable video ({type(exc).__name__})") from None
    if count is not None and len(out) != count:
        raise DataError(f"{path}: holds {len(out)} of the {count} frames from frame {start} its metadata names")
    return np.stack(out) if out else np.zeros((0, 0, 0, 3), np.uint8)
