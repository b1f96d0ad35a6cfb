"""Find the target among the perceived objects by its colour (the paper's black cuboid).

Input: an RGB image (H, W, 3) uint8 *aligned to the depth image* the boxes came from — same
size, same pinhole, pixel (u, v) of the colour is pixel (u, v) of the depth. The twin's rendered
RGB is aligned by construction; a RealSense colour frame is aligned to depth by librealsense's
``rs.align(rs.stream.depth)`` before it is passed here. Units: colour channels 0–255.

A pixel *matches* when every channel is within ``tol`` of the target colour (Chebyshev distance,
robust to the grey of shading on a black object). Each detected object owns the grid cells of
its cap and side faces (``PerceptionResult.object_labels``); a cell covers ``block × block``
image pixels (see `PerceptionResult`), and its match is the fraction of its pixels that match.
The target is the object with the highest mean match over its cells, if that mean is at least
``min_fraction`` and the object has at least ``min_cells`` cells; otherwise there is none (the
target is hidden, or not seen well enough). Never more than one object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from twin.errors import UsageError
from twin.perception.pipeline import PerceptionResult


@dataclass(frozen=True)
class TargetColour:
    """The target's colour (RGB, 0–255; default black) and the matching thresholds."""

    rgb: tuple[int, int, int] = (0, 0, 0)
    tol: int = 64
    min_fraction: float = 0.4
    min_cells: int = 8

    def __post_init__(self) -> None:
        if len(self.rgb) != 3 or not all(0 <= int(c) <= 255 for c in self.rgb):
            raise UsageError(f"target colour must be three values in 0..255, got {self.rgb!r}")
        if not 0 < self.tol <= 255:
            raise UsageError(f"colour tolerance must be in 1..255, got {self.tol!r}")
        if not 0 < self.min_fraction <= 1:
            raise UsageError(f"min_fraction must be in (0, 1], got {self.min_fraction!r}")

    @staticmethod
    def parse(text: str) -> TargetColour:
        """``"black"``, ``"white"`` or ``"R,G,B"`` (0–255)."""
        named = {"black": (0, 0, 0), "white": (255, 255, 255)}
        if text.strip().lower() in named:
            return TargetColour(named[text.strip().lower()])
        parts = text.split(",")
        try:
            rgb = tuple(int(p) for p in parts)
        except ValueError:
            rgb = ()
        if len(rgb) != 3:
            raise UsageError(f"target colour {text!r}: use black, white or R,G,B (0..255)")
        return TargetColour((rgb[0], rgb[1], rgb[2]))


def colour_mask(rgb: NDArray[np.uint8], colour: TargetColour) -> NDArray[np.bool_]:
    """(H, W) True where the pixel matches ``colour``."""
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] < 3:
        raise UsageError(f"colour image must be (H, W, 3), got shape {img.shape}")
    diff = np.abs(img[..., :3].astype(np.int16) - np.asarray(colour.rgb, dtype=np.int16))
    out: NDArray[np.bool_] = diff.max(axis=2) <= colour.tol
    return out


def cell_match(rgb: NDArray[np.uint8], result: PerceptionResult,
               colour: TargetColour) -> NDArray[np.float64]:
    """Fraction of matching pixels of every grid cell of ``result`` (shape of its grid)."""
    mask = colour_mask(rgb, colour).astype(np.float64)
    b = result.block
    h, w = mask.shape[0] // b, mask.shape[1] // b
    frac = mask[:h * b, :w * b].reshape(h, b, w, b).mean(axis=(1, 3))
    frac = frac[::result.stride, ::result.stride]
    gh, gw = result.object_labels.shape
    if frac.shape != (gh, gw):
        raise UsageError(f"colour image {rgb.shape[:2]} does not fit the depth grid {gh}x{gw}; "
                         "align the colour to the depth image first")
    return frac


def find_target(rgb: NDArray[np.uint8], result: PerceptionResult,
                colour: TargetColour | None = None) -> tuple[int | None, float]:
    """Index into ``result.boxes`` of the target and its match score (None, best score: none)."""
    colour = colour if colour is not None else TargetColour()
    labels = result.object_labels.ravel()
    keep = labels >= 0
    if not np.any(keep) or not result.boxes:
        return None, 0.0
    frac = cell_match(rgb, result, colour).ravel()[keep]
    lab = labels[keep]
    n = len(result.boxes)
    cells = np.bincount(lab, minlength=n)[:n]
    score = np.bincount(lab, weights=frac, minlength=n)[:n] / np.maximum(cells, 1)
    score[cells < colour.min_cells] = 0.0
    best = int(np.argmax(score))
    if score[best] >= colour.min_fraction:
        return best, float(score[best])
    return None, float(score[best])
