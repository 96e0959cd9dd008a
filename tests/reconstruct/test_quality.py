import numpy as np
import pytest

from vpdr.geometry import compose_poses, geodesic_angle, invert_pose, look_at, random_rotation, so3_exp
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


@pytest.fixture(scope="module")
def chair_rgbd(tmp_path_factory):
    """A synthetic RGBD chair (sensor depth with noise and holes) and its true cameras."""
    synth = pytest.importorskip("vpdr.synth", reason="vpdr.synth (the generator) is not available")
    from vpdr.io import sequence as seqio

    root = tmp_path_factory.mktemp("chair_rgbd")
    cfg = synth.SynthConfig(height=120, width=160, n_frames=(20, 20), arc_deg=(90.0, 90.0), gt_points=2000)
    synth.generate_sequence("chair", 0, root / "seq", root / "gt", cfg, seed=0)
    K = seqio.read_intrinsics(root / "seq" / seqio.INTRINSICS)["K"]
    D = np.stack([seqio.read_depth_png(f) for f in seqio.list_frames(root / "seq" / seqio.DEPTH_DIR)])
    images = np.stack([seqio.read_rgb(f) for f in seqio.list_frames(root / "seq" / seqio.RGB_DIR)])
    cams = seqio.read_cameras(root / "gt" / seqio.CAMERAS)
    return D, K, cams["R"], cams["T"], images


def test_frame_agreement_is_high_on_a_true_path_and_drops_where_the_path_breaks(chair_rgbd):
    from vpdr.reconstruct.quality import frame_agreement

    D, K, R, T, images = chair_rgbd
    # a frame agrees with itself exactly
    same = frame_agreement(D[[3, 3]], K, R[[3, 3]], T[[3, 3]], images[[3, 3]])
    assert same[0] == 1.0
    good = frame_agreement(D, K, R, T, images)
    assert good.shape == (len(D) - 1,) and good.min() > 0.7, good.min()
    # a rigid break (a tracker settling in a wrong minimum): from frame k on every camera is
    # g_u h with h = g_k^-1 P g_k, P a 3-degree pan, so camera k is panned and the path after it
    # keeps its shape
    k = len(R) // 2
    P = so3_exp(np.radians(3.0) * np.array([0.0, 1.0, 0.0]))
    Rk_inv, Tk_inv = invert_pose(R[k], T[k])
    Rh, Th = compose_poses(Rk_inv, Tk_inv, *compose_poses(P, np.zeros(3), R[k], T[k]))
    Rb, Tb = R.copy(), T.copy()
    Rb[k:], Tb[k:] = compose_poses(R[k:], T[k:], Rh, Th)
    bad = frame_agreement(D, K, Rb, Tb, images)
    assert bad[k - 1] < 0.5, bad[k - 1]
    assert np.allclose(np.delete(bad, k - 1), np.delete(good, k - 1))  # only the break changed
    q = compute_quality(len(R), Rb, Tb, np.arange(len(R)) * 2, agreement=bad)
    status, reason = gate(q, QualityConfig())
    assert status == "excluded" and f"frames {2 * (k - 1)}-{2 * k} agree on only" in reason
    assert gate(compute_quality(len(R), R, T, np.arange(len(R)), agreement=good), QualityConfig()) == ("ok", "")
    # auto exposure: later frames 30% brighter read the same
    brighter = images.copy()
    brighter[k:] = np.clip(images[k:].astype(np.float64) * 1.3, 0, 255).astype(np.uint8)
    exposed = frame_agreement(D, K, R, T, brighter)
    assert exposed.min() > 0.7, exposed.min()
    with pytest.raises(ValueError, match="frame_agreement"):
        frame_agreement(D, K, R[:-1], T, images)


def test_an_uneven_but_true_path_is_not_excluded_by_default():
    """Hand-held captures are uneven (RedKitchen's reference path: instability 4.1): reported, not gated."""
    R, T = circle()
    keep = np.r_[0:20, 24:40]  # one step 4x the others: the camera sped up (numbered as consecutive)
    q = compute_quality(len(keep), R[keep], T[keep], np.arange(len(keep)), points_per_image=np.full(len(keep), 100.0))
    assert q["path_instability"] > 2.0
    assert gate(q, QualityConfig()) == ("ok", "")
    status, reason = gate(q, QualityConfig(max_path_instability=0.5))
    assert status == "excluded" and "camera path instability" in reason


def test_viewing_distance_pins_the_alignment_of_a_short_scan(rng):
    """A room-scan-like pass: 30 cameras on a 0.3 m line looking at a wall 2 m away, each rotated
    by ~0.5 deg of noise and its centre moved by 2 cm (RedKitchen RGBD: 1.7 cm). Fitted with the
    viewing distance, the errors read the noise; with the path radius (0.09 m) the alignment itself
    adds error."""
    n = 30
    eye = np.stack([np.linspace(0, 0.3, n), np.zeros(n), np.full(n, 1.5)], 1)
    R, T = look_at(eye, eye + [0.0, 2.0, 0.0])
    noise = np.stack([so3_exp(rng.normal(scale=np.radians(0.5) / np.sqrt(3), size=3)) for _ in range(n)])
    C = eye + rng.normal(scale=0.02 / np.sqrt(3), size=(n, 3))
    Rn = noise @ R
    Tn = -(Rn @ C[..., None])[..., 0]
    true_noise = np.median(np.degrees(geodesic_angle(Rn, R)))
    near = errors_against_ground_truth(Rn, Tn, np.arange(n), R, T, metric=True, view_depth=2.0)
    far = errors_against_ground_truth(Rn, Tn, np.arange(n), R, T, metric=True)
    assert near["rot_err_med_deg"] == pytest.approx(true_noise, abs=0.1), (near, true_noise)
    assert far["rot_err_med_deg"] > 1.1 * near["rot_err_med_deg"]  # measured 0.51 vs 0.43
