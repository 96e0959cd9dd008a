"""CO3D sequences as training captures: a generated sequence written in CO3D's layout (PyTorch3D NDC
cameras in the category folder's frame_annotations.jgz) is detected and ingested, and its reference
poses come back as the generator's to 1e-6."""

from __future__ import annotations

import gzip
import json
import shutil

import numpy as np
import pytest

from vpdr.ingest import detect_layout, ingest_sequence
from vpdr.io import sequence as seqio
from vpdr.synth import SynthConfig, generate_sequence
from vpdr.testsets import AnnotatedImage, FolderTestSet, write_testset


@pytest.fixture(scope="module")
def co3d_category(tmp_path_factory):
    """(category folder, generator's cameras) with one sequence ``306_3269_1234`` in CO3D's layout."""
    tmp = tmp_path_factory.mktemp("co3d")
    generate_sequence("car", 0, tmp / "seq", tmp / "gt", SynthConfig(height=60, width=80, n_frames=(6, 6),
                                                                      max_step_deg=0.0), seed=3)
    cams = seqio.read_cameras(tmp / "gt" / seqio.CAMERAS)
    frames = seqio.list_frames(tmp / "seq" / seqio.RGB_DIR)
    records = [AnnotatedImage(name=str(f), image=f, K=cams["K"][i], R=cams["R"][i], T=cams["T"][i],
                              instance="306_3269_1234", image_hw=(60, 80)) for i, f in enumerate(frames)]
    write_testset(FolderTestSet(format="plain", root=tmp, images=records), tmp / "car", "co3d", "car",
                  intrinsics_format="ndc_norm_image_bounds")  # CO3D v1's
    (tmp / "car" / "set_lists").mkdir()  # CO3Dv2 keeps these beside the sequences
    return tmp / "car", cams


def test_co3d_sequence_is_detected_and_ingested(co3d_category, tmp_path):
    cat, cams = co3d_category
    seq = cat / "306_3269_1234"
    assert detect_layout(seq) == "co3d"
    with pytest.raises(ValueError, match="unknown capture layout.*CO3D"):
        detect_layout(cat / "set_lists")
    info = ingest_sequence(seq, tmp_path / "seq", tmp_path / "gt")
    assert info["layout"] == "co3d" and info["n_frames"] == 6 and info["model"] == "PINHOLE"
    assert len(seqio.list_frames(tmp_path / "seq" / seqio.RGB_DIR)) == 6
    intr = seqio.read_intrinsics(tmp_path / "seq" / seqio.INTRINSICS)
    np.testing.assert_allclose(intr["K"], cams["K"][0], atol=1e-6)
    ref = seqio.read_cameras(tmp_path / "gt" / seqio.CAMERAS)
    for k in ("K", "R", "T"):
        np.testing.assert_allclose(ref[k], cams[k], atol=1e-6, err_msg=k)


def test_co3d_frame_with_a_bad_camera_names_the_file_and_frame(co3d_category, tmp_path):
    cat = tmp_path / "car"
    shutil.copytree(co3d_category[0], cat)
    path = cat / "frame_annotations.jgz"
    with gzip.open(path, "rt") as f:
        frames = json.load(f)
    frames[3]["viewpoint"]["R"] = [[1.0, 0.0], [0.0, 1.0]]
    with gzip.open(path, "wt") as f:
        json.dump(frames, f)
    with pytest.raises(ValueError, match=r"annotations\.jgz: frame 306_3269_1234/3: viewpoint\.R: expected shape"):
        ingest_sequence(cat / "306_3269_1234", tmp_path / "seq", tmp_path / "gt")
