"""Perception: depth image → point cloud → surfaces → per-object boxes (paper, Section II.B).

Pure functions on numpy arrays; the renderer lives in `twin.perception.camera`. Entry point: `perceive`.
Point-cloud stages run on open3d (`twin.perception.cloud`; open3d types stay inside it), noisy
frames go through `twin.perception.denoise`, and the target is found by its colour in the RGB
image aligned to the depth (`twin.perception.target`).
"""

from twin.perception.boxes import BoxFitParams
from twin.perception.deproject import deproject, project
from twin.perception.pipeline import PerceptionParams, PerceptionResult, perceive

__all__ = ["BoxFitParams", "PerceptionParams", "PerceptionResult", "deproject", "perceive",
           "project"]
