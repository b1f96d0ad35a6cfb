"""Perception: depth image → point cloud → surfaces → per-object boxes (paper, Section II.B).

Pure functions on numpy arrays; the renderer lives in `twin.camera`. Entry point: `perceive`.
"""

from twin.perception.boxes import BoxFitParams
from twin.perception.deproject import deproject, project
from twin.perception.pipeline import PerceptionParams, PerceptionResult, perceive

__all__ = ["BoxFitParams", "PerceptionParams", "PerceptionResult", "deproject", "perceive",
           "project"]
