import numpy as np
import pytest

from vpdr.geometry import compose_poses, look_at, random_rotation, so3_exp
from vpdr.reconstruct.quality import (
    QualityConfig,
    compute_quality,
    errors_against_ground_truth,
    gate,
    path_instability,
)


def circle(n=40, radius=3.0):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    eye = np.stack([radius * np.cos(a), radius * np.sin(a), np.full(n, 1.0)], 1)
    return look_at(eye, np.zeros((n, 3)))


def test_even_path_is_stable_and_a_jump_is_not():
    R, T = circle()
    f = np.arange(len(R))
    assert path_instability(R, T, f) < 1e-9
    # frames selected with a variable stride are not a jump
    keep = np.sort(np.r_[0:40:3, 1:40:7])
    keep = np.unique(keep)
    assert path_instability(R[keep], T[keep], f[keep]) < 0.05
    # a garbage model: one camera far off the path
    T2 = T.copy()
    T2[20] += [0, 0, 4.0]
    assert path_instability(R, T2, f) > 1.0


def test_gate_names_every_failed_check():
    R, T = circle()
    q = compute_quality(100, R, T, np.arange(40), points_per_image=np.full(40, 5.0))
    status, reason = gate(q, QualityConfig())
    assert status == "excluded"
    assert "registered fraction 0.40 < 0.8" in reason
    assert "5.0 3D points per image < 15.0" in reason
    q = compute_quality(40, R, T, np.arange(40), points_per_image=np.full(40, 100.0))
    assert gate(q, QualityConfig()) == ("ok", "")
    assert gate(q, QualityConfig(), failure="COLMAP aborted") == ("excluded", "COLMAP aborted")


def test_errors_against_ground_truth_after_sim3(rng):
    R, T = circle()
    Rh, Th, lam = random_rotation(rng), rng.normal(size=3), 0.4
    Rr, Tr = compose_poses(R, T, Rh, Th)
    Rr = Rr.copy()
    Rr[5] = so3_exp(np.array([0.0, 0.0, np.deg2rad(2.0)])) @ Rr[5]
    idx = np.arange(0, 40, 2)
    e = errors_against_ground_truth(Rr[idx], lam * Tr[idx], idx, R, T, metric=False)
    assert e["rot_err_med_deg"] < 1e-6
    assert e["centre_err_med_rel"] < 1e-6
    assert e["alignment_scale"] == pytest.approx(1 / lam)
