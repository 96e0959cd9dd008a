"""Users' captures in other layouts and formats -> the project's sequence layout.

- :func:`detect_layout`, :func:`ingest_sequence` (:mod:`vpdr.ingest.layouts`): image folders (with
  optional OpenCV distortion), Redwood/LDOS and 7-Scenes RGBD, Middlebury, nerfstudio and CO3D captures.
- :mod:`vpdr.ingest.formats`: readers of reference-pose files (7-Scenes ``.pose.txt``, Middlebury
  ``*_par.txt``, ``transforms.json``, COLMAP text models) into world-to-camera OpenCV cameras.

Command line: ``python -m vpdr.ingest SRC DST [--ground-truth GTDIR] [--layout L] [--depth-scale S]``.
"""

from vpdr.ingest.formats import (
    read_7scenes_poses,
    read_colmap_text_model,
    read_middlebury_par,
    read_transforms_json,
)
from vpdr.ingest.layouts import LAYOUTS, IngestConfig, detect_layout, ingest_sequence

__all__ = [
    "LAYOUTS",
    "IngestConfig",
    "detect_layout",
    "ingest_sequence",
    "read_7scenes_poses",
    "read_colmap_text_model",
    "read_middlebury_par",
    "read_transforms_json",
]
