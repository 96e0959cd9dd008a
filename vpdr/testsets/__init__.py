"""Users' single-image test sets in three formats (``categories.<c>.testset: FOLDER``).

- ``plain`` (:mod:`vpdr.testsets.plain`): the project's ``annotations.json`` (per image K, R, T
  world-to-camera, optional box, mask and point cloud); the synthetic test set is in it;
- ``pascal3d`` (:mod:`vpdr.testsets.pascal3d`): Pascal3D+'s ``Annotations/<class>_pascal/*.mat``,
  ``Images/``, ``CAD/`` (the paper's benchmark);
- ``co3d`` (:mod:`vpdr.testsets.co3d`): a CO3D / CO3Dv2 category folder.

:func:`detect_format` tells them apart as :func:`vpdr.ingest.detect_layout` does capture layouts;
:func:`read_testset` reads one into :class:`FolderTestSet` records (a record that cannot be read is
kept in ``errors``, named by its annotation file and image, and the others are still read);
:func:`write_testset` writes records in any of the formats. Images become the single-image
protocol's crops in :func:`vpdr.evaluate.testsets.load_folder_testset`.
"""

from __future__ import annotations

from pathlib import Path

from vpdr.testsets.co3d import FRAME_ANNOTATIONS, co3d_sequence_cameras, read_co3d, write_co3d
from vpdr.testsets.pascal3d import ANNOTATIONS_DIR, read_pascal3d, write_pascal3d
from vpdr.testsets.plain import ANNOTATIONS, read_plain, write_plain
from vpdr.testsets.records import AnnotatedImage, FolderTestSet, check_box, check_camera, read_cloud

FORMATS = ("plain", "pascal3d", "co3d")


def detect_format(folder) -> str:
    """Which of :data:`FORMATS` a test-set folder is in (ValueError naming what each needs)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder}: not a folder (categories.<category>.testset names a test-set folder)")
    if (folder / ANNOTATIONS).is_file():
        return "plain"
    if (folder / FRAME_ANNOTATIONS).is_file():
        return "co3d"
    if (folder / ANNOTATIONS_DIR).is_dir():
        return "pascal3d"
    raise ValueError(f"{folder}: unknown test-set format. Expected one of: {ANNOTATIONS} (plain: per image K, R, T, "
                     f"box, mask); {ANNOTATIONS_DIR}/<class>_pascal/*.mat + Images/ + CAD/ (Pascal3D+); "
                     f"{FRAME_ANNOTATIONS} + <sequence>/images/ (CO3D)")


def read_testset(folder, fmt: str = "auto", category: str | None = None) -> FolderTestSet:
    """Read a test-set folder in ``fmt`` (one of :data:`FORMATS`, or ``auto`` to detect it).

    Args:
        category: the category, to pick the Pascal3D+ class folder ``<category>_pascal``.
    """
    fmt = detect_format(folder) if fmt == "auto" else fmt
    if fmt == "plain":
        return read_plain(folder)
    if fmt == "pascal3d":
        return read_pascal3d(folder, category)
    if fmt == "co3d":
        return read_co3d(folder)
    raise ValueError(f"test-set format: expected one of {FORMATS} or 'auto', got {fmt!r}")


def write_testset(ts: FolderTestSet, out, fmt: str, category: str, **kw) -> dict:
    """Write ``ts`` to the folder ``out`` in ``fmt``; ``kw`` go to the format's writer
    (``intrinsics_format`` for CO3D). Returns the writer's summary (Pascal3D+: the largest axis
    turn of :func:`write_pascal3d`)."""
    if fmt == "plain":
        write_plain(ts, out)
        return {}
    if fmt == "pascal3d":
        return write_pascal3d(ts, out, category)
    if fmt == "co3d":
        write_co3d(ts, out, category, **kw)
        return {}
    raise ValueError(f"test-set format: expected one of {FORMATS}, got {fmt!r}")


__all__ = [
    "FORMATS",
    "AnnotatedImage",
    "FolderTestSet",
    "check_box",
    "check_camera",
    "co3d_sequence_cameras",
    "detect_format",
    "read_cloud",
    "read_testset",
    "write_testset",
]
