"""COLMAP SfM (vpdr.reconstruct.sfm) against ground truth: real photographs (Middlebury templeSR)
and the synthetic car; failure reporting on textureless input; determinism."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from vpdr.frames import FramesConfig, extract_frames
from vpdr.geometry import align_poses_sim3, camera_centre, geodesic_angle, intrinsics_matrix, look_at, so3_exp
from vpdr.io import sequence as seqio
from vpdr.reconstruct.sfm import (
    SfMConfig,
    _diagnose,
    _step_ratio,
    aim_angle,
    check_model,
    link_ratio,
    longest_unbroken_run,
    run_sfm,
    sequential_pairs,
)

# ------------------------------------------------------------------------------------------------
# helpers


def read_templeSR(root: Path):
    """Middlebury ``templeSR_par.txt``: name k11..k33 r11..r33 t1..t3, P = K [R | t] world-to-camera."""
    lines = (root / "templeSR_par.txt").read_text().split("\n")
    rows = sorted(ln.split() for ln in lines[1:] if ln.strip())
    names = [r[0] for r in rows]
    K = np.array([float(x) for x in rows[0][1:10]]).reshape(3, 3)
    R = np.array([[float(x) for x in r[10:19]] for r in rows]).reshape(-1, 3, 3)
    T = np.array([[float(x) for x in r[19:22]] for r in rows])
    return names, K, R, T


def pose_errors(res, R_gt, T_gt, radius):
    """Median rotation error (deg) and camera-centre error (fraction of radius) after Sim(3)."""
    m = res.registered
    a = align_poses_sim3(res.R[m], res.T[m], R_gt[m], T_gt[m])
    rot = np.degrees(geodesic_angle(a["R"], R_gt[m]))
    centre = np.linalg.norm(camera_centre(a["R"], a["T"]) - camera_centre(R_gt[m], T_gt[m]), axis=1) / radius
    return float(np.median(rot)), float(np.median(centre)), a


def synth_car_sfm(tmp_path_factory):
    """The synthetic car (default toy settings) through extract_frames + run_sfm, cached per session.

    The same function is in test_dense.py (its dense-depth test needs these cameras): the cache
    file makes the sequence reconstruct once per session whichever file runs first.
    """
    synth = pytest.importorskip("vpdr.synth", reason="vpdr.synth (the generator) is not available")
    root = tmp_path_factory.getbasetemp() / "synth_car_rgb"
    cache = root / "sfm.pkl"
    if not cache.exists():
        seq, gt = root / "seq", root / "gt"
        synth.generate_sequence("car", 0, seq, gt, synth.SynthConfig(), seed=0)
        intr = seqio.read_intrinsics(seq / seqio.INTRINSICS)
        frames = root / "frames"
        df = extract_frames(seq / seqio.VIDEO, frames / "images", intr, FramesConfig(max_frames=None),
                            index_path=frames / "frames.parquet")
        sf = df[df.selected].source_frame.to_numpy()
        res = run_sfm(root / "frames" / "images", root / "sfm", np.array(df.attrs["K"]), SfMConfig(threads=2),
                      source_frames=sf)
        cache.write_bytes(pickle.dumps({"res": res, "source_frames": sf}))
    d = pickle.loads(cache.read_bytes())
    cams = seqio.read_cameras(root / "gt" / seqio.CAMERAS)
    meta = json.loads((root / "gt" / seqio.META).read_text())
    return d["res"], d["source_frames"], cams, meta, root


# ------------------------------------------------------------------------------------------------
# fast tests (no COLMAP or tiny COLMAP runs)


def test_sequential_pairs_window_quadratic_and_loop():
    n = 40
    pairs = sequential_pairs(n, overlap=5, quadratic=True, loop_closure=True, loop_overlap=3)
    assert len(pairs) == len(set(pairs)) and all(i < j for i, j in pairs)
    s = set(pairs)
    assert all((i, i + d) in s for i in range(n - 5) for d in range(1, 6))  # sliding window
    assert (0, 32) in s and (3, 19) in s  # 2^k ahead links frames far apart
    assert {(i, j) for i in range(3) for j in range(37, 40)} <= s  # the circle closes
    window_only = sequential_pairs(n, 5, False, False, 3)
    assert len(window_only) == sum(min(5, n - 1 - i) for i in range(n))
    # sequential matching must stay far cheaper than exhaustive on a long video
    assert len(sequential_pairs(100, 10, True, True, 5)) < 0.35 * (100 * 99 // 2)


def test_step_ratio_and_diagnosis_catch_a_jumping_path():
    """The no-ground-truth check that caught every garbage model (FACTS): a jump in the path."""
    n = 24
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    eye = np.stack([3 * np.cos(ang), 3 * np.sin(ang), np.ones(n)], -1)
    R, T = look_at(eye, np.zeros((n, 3)))
    reg = np.ones(n, bool)
    sf = np.arange(n)
    assert _step_ratio(R, T, reg, sf) == pytest.approx(1.0, abs=1e-6)
    # an unregistered frame and uneven sampling do not count as jumps (steps per source frame)
    reg2 = reg.copy()
    reg2[5] = False
    assert _step_ratio(R, T, reg2, sf) < 1.01
    eye_bad = eye.copy()
    eye_bad[12] += [1.5, 0.0, 0.5]  # one camera thrown off the circle
    Rb, Tb = look_at(eye_bad, np.zeros((n, 3)))
    ratio = _step_ratio(Rb, Tb, reg, sf)
    assert ratio > 1.7
    cfg = SfMConfig(max_step_ratio=1.5)  # off by default (SfMConfig): the check itself still works
    res = {"registered": reg, "step_ratio": ratio, "points_per_image": 100.0}
    assert "camera path jumps" in _diagnose(res, cfg, "")
    res = {"registered": reg, "step_ratio": 1.05, "points_per_image": 6.0}
    assert "3D points per registered image" in _diagnose(res, cfg, "")
    res = {"registered": np.r_[np.ones(2, bool), np.zeros(n - 2, bool)], "step_ratio": np.nan,
           "points_per_image": 50.0}
    assert "registered only 2 of 24" in _diagnose(res, cfg, "No good initial image pair found")
    assert _diagnose({"registered": reg, "step_ratio": 1.05, "points_per_image": 50.0}, cfg, "") == ""


def test_aim_angle_measures_how_well_the_cameras_aim_at_one_point():
    """Cameras on a ring looking at its centre aim at it (0 deg); each turned by 10 deg about a
    random axis perpendicular to its optical axis, 10 deg; a room scan looking outwards, > 90 deg
    (the point nearest every axis is behind the cameras); the check fails an object model beyond the
    limit and leaves the room scan alone."""
    rng = np.random.default_rng(0)
    n = 24
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    eye = np.stack([3 * np.cos(a), 3 * np.sin(a), 1 + 0.3 * np.sin(3 * a)], 1)
    R, T = look_at(eye, np.zeros((n, 3)))
    reg = np.ones(n, bool)
    assert aim_angle(R, T, reg) == pytest.approx(0.0, abs=1e-6)
    ax = rng.normal(size=(n, 3))
    ax -= (ax * R[:, 2]).sum(1, keepdims=True) * R[:, 2]  # perpendicular to each optical axis
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    Rt = np.einsum("nij,njk->nik", R, so3_exp(np.deg2rad(10.0) * ax))  # world-to-camera turned in the world
    Tt = -np.einsum("nij,nj->ni", Rt, eye)
    assert 7.0 < aim_angle(Rt, Tt, reg) < 13.0
    Ro, To = look_at(eye, 2 * eye)  # looking away from the centre
    assert aim_angle(Ro, To, reg) > 90.0
    assert np.isnan(aim_angle(R, T, np.arange(n) < 2))
    res = {"registered": reg, "step_ratio": 1.0, "points_per_image": 50.0, "aim_deg": aim_angle(Rt, Tt, reg)}
    assert "do not aim at one object" in _diagnose(res, SfMConfig(), "")  # 10 deg > the default 5
    assert _diagnose(res, SfMConfig(max_aim_deg=float("inf")), "") == ""
    res["aim_deg"] = aim_angle(Ro, To, reg)  # a room scan aims at nothing: not judged by aim
    assert _diagnose(res, SfMConfig(), "") == ""


def test_link_ratio_skips_unmatched_pairs_and_finds_the_weakest():
    shared = np.array([300, 5, 200, 0])
    inliers = np.array([400, 250, 210, 3])  # the last pair has too few matches to count
    assert link_ratio(shared, inliers, 15) == (pytest.approx(0.02), 1)
    r, k = link_ratio(np.array([0]), np.array([0]), 15)
    assert np.isnan(r) and k == -1


# ------------------------------------------------------------------------------------------------
# the wrong-model checks on faults injected into a good real COLMAP model
#
# Which wrong model COLMAP returns on hard input changes from one CPU to the next (weakly textured
# renders: benchmarks/bench_sfm_checks.py, README "Repeatability"), so these tests do not pin what
# one seed does on hard input. They take the default synthetic car's real COLMAP model (within
# 0.35 deg of the truth on every machine measured), break it in a known way with pycolmap, let
# COLMAP's own observation filter drop what no longer fits (as it does after bundle adjustment),
# and run the same checks run_sfm runs (check_model) against the real database.


def _car_model(tmp_path_factory):
    """The synthetic car's SfM result, its COLMAP model (a fresh copy), database and ground truth."""
    import pycolmap

    res, sf, cams, meta, root = synth_car_sfm(tmp_path_factory)
    return res, pycolmap.Reconstruction(res.model_dir), root / "sfm" / "database.db", sf, cams, meta


def _move_cameras(rec, image_ids, Rh: np.ndarray, th: np.ndarray) -> None:
    """Move the cameras of ``image_ids`` with the world motion x' = Rh x + th (g' = g h^-1)."""
    import pycolmap

    for iid in image_ids:
        img = rec.images[iid]
        g = img.cam_from_world()
        R = g.rotation.matrix() @ Rh.T
        T = g.translation - R @ th
        rec.frames[img.frame_id].set_cam_from_world(img.camera_id, pycolmap.Rigid3d(pycolmap.Rotation3d(R), T))


def _filter_like_colmap(rec) -> int:
    """COLMAP's post-bundle-adjustment filter (its mapper's defaults: 4 px, 1.5 deg)."""
    import pycolmap

    return pycolmap.ObservationManager(rec).filter_all_points3D(4.0, 1.5)


def _image_ids_from(rec, names: list[str], first: int) -> set[int]:
    return {iid for iid, im in rec.images.items() if im.has_pose and names.index(im.name) >= first}


def _rigid_break(rec, names: list[str], first: int, angle_deg: float) -> None:
    """Frames ``first``.. turn rigidly about the points' centroid with their 3D points: two
    consistent parts glued wrongly, the break between frames first - 1 and first. A track seen by
    both parts is split in two (each part triangulated its own, as in a model that broke)."""
    import pycolmap

    after = _image_ids_from(rec, names, first)
    c = np.mean([p.xyz for p in rec.points3D.values()], axis=0)
    Rh = so3_exp(np.radians(angle_deg) * np.array([0.6, 0.0, 0.8]))
    th = c - Rh @ c
    _move_cameras(rec, after, Rh, th)
    for pid in list(rec.points3D):
        p = rec.points3D[pid]
        els = [(el.image_id, el.point2D_idx) for el in p.track.elements]
        late = [e for e in els if e[0] in after]
        if len(late) == len(els):
            p.xyz = Rh @ p.xyz + th
        elif late:
            xyz, color = p.xyz.copy(), p.color.copy()
            rec.delete_point3D(pid)
            for part, x in (([e for e in els if e[0] not in after], xyz), (late, Rh @ xyz + th)):
                if len(part) >= 2:
                    rec.add_point3D(x, pycolmap.Track([pycolmap.TrackElement(*e) for e in part]), color)
    _filter_like_colmap(rec)


def _rotation_errors(res, cams, sf) -> np.ndarray:
    """Per registered frame rotation error (deg) after Sim(3) to the ground truth."""
    m = res.registered
    a = align_poses_sim3(res.R[m], res.T[m], cams["R"][sf][m], cams["T"][sf][m])
    return np.degrees(geodesic_angle(a["R"], cams["R"][sf][m]))


@pytest.mark.slow
def test_check_model_is_run_sfms_check_and_keeps_a_good_model(tmp_path_factory):
    """check_model on run_sfm's own model gives run_sfm's verdict and figures; COLMAP's filter alone
    does not make a good model look broken (the control for the faults below)."""
    res, rec, db, sf, cams, _ = _car_model(tmp_path_factory)
    same = check_model(res.model_dir, db, res.image_names, SfMConfig(), source_frames=sf)
    assert res.ok and same.ok, (res.reason, same.reason)
    np.testing.assert_array_equal(same.R, res.R)
    np.testing.assert_array_equal(same.link_shared, res.link_shared)
    np.testing.assert_array_equal(same.link_inliers, res.link_inliers)
    assert same.link_ratio == res.link_ratio and same.step_ratio == res.step_ratio
    _filter_like_colmap(rec)
    kept = check_model(rec, db, res.image_names, SfMConfig(), source_frames=sf)
    assert kept.ok, kept.reason
    assert kept.link_ratio > 0.5 and kept.step_ratio < 1.5
    assert np.median(_rotation_errors(kept, cams, sf)) < 1.0


@pytest.mark.slow
def test_a_rigid_break_is_failed_and_cut(tmp_path_factory):
    """A 15 deg rigid break a third of the way round: failed, the pair named; with split_at_breaks
    the longer side is kept and is right."""
    res, rec, db, sf, cams, _ = _car_model(tmp_path_factory)
    names = res.image_names
    first = len(names) // 3
    _rigid_break(rec, names, first, 15.0)
    broken = check_model(rec, db, names, SfMConfig(), source_frames=sf)
    err = _rotation_errors(broken, cams, sf)
    assert err.max() > 5.0, err  # the fault is real: the model is wrong against the ground truth
    assert not broken.ok and f"breaks between frames {names[first - 1]} and {names[first]}" in broken.reason
    assert broken.link_ratio < 0.05 and broken.weakest_link == (names[first - 1], names[first])
    cut = check_model(rec, db, names, SfMConfig(split_at_breaks=True), source_frames=sf)
    assert cut.ok, cut.reason
    assert cut.breaks == [(names[first - 1], names[first])]
    assert not cut.registered[:first].any() and cut.registered[first:].sum() == res.registered[first:].sum()
    assert _rotation_errors(cut, cams, sf).max() < 1.0
    assert np.isnan(cut.R[:first]).all() and (cut.n_points3D[:first] == 0).all()


@pytest.mark.slow
def test_collapsed_camera_centres_are_failed_by_the_step_guard(tmp_path_factory):
    """Right rotations, centres of the middle 60% of the path pulled onto a point (the collapsed
    models COLMAP returned on weakly textured cars, bench_sfm_checks.py). The observations are
    left as they are, as in those models, whose link ratio (0.24-0.33) passed: only the camera-step
    guard can see this fault."""
    res, rec, db, sf, cams, meta = _car_model(tmp_path_factory)
    names = res.image_names
    n = len(names)
    mid = {iid for iid, im in rec.images.items() if 0.2 * n <= names.index(im.name) < 0.8 * n}
    C = {iid: rec.images[iid].projection_center() for iid in mid}
    c = np.mean([im.projection_center() for im in rec.images.values()], axis=0)
    for iid in mid:  # centre C pulled to c + 0.02 (C - c), rotation kept
        _move_cameras(rec, [iid], np.eye(3), 0.98 * (c - C[iid]))
    bad = check_model(rec, db, names, SfMConfig(), source_frames=sf)
    m = bad.registered
    Rg, Re = cams["R"][sf][m], bad.R[m]
    rel = np.degrees(geodesic_angle(Re[1:] @ np.swapaxes(Re[:-1], 1, 2), Rg[1:] @ np.swapaxes(Rg[:-1], 1, 2)))
    assert rel.max() < 1.0, rel.max()  # every relative rotation right ...
    a = align_poses_sim3(bad.R[m], bad.T[m], Rg, cams["T"][sf][m])
    centre = np.linalg.norm(camera_centre(a["R"], a["T"]) - camera_centre(Rg, cams["T"][sf][m]), axis=1)
    assert np.median(centre) > 0.2 * meta["path_radius"]  # ... but the path is wrong
    assert bad.link_ratio == res.link_ratio
    assert not bad.ok and "camera path jumps" in bad.reason and bad.step_ratio > 20.0 * 5, bad.step_ratio


def _flip_frame(rec, name: str) -> None:
    """Turn frame ``name`` 180 deg about its optical axis (centre kept), then COLMAP's filter."""
    import pycolmap

    iid = next(i for i, im in rec.images.items() if im.name == name)
    img = rec.images[iid]
    g = img.cam_from_world()
    R = np.diag([-1.0, -1.0, 1.0]) @ g.rotation.matrix()
    T = -R @ img.projection_center()
    rec.frames[img.frame_id].set_cam_from_world(img.camera_id, pycolmap.Rigid3d(pycolmap.Rotation3d(R), T))
    _filter_like_colmap(rec)


@pytest.mark.slow
def test_a_flipped_frame_is_a_break(tmp_path_factory):
    """One frame turned 180 deg about its optical axis (centre kept): COLMAP's filter drops its
    observations, and the link to its neighbours names it."""
    res, rec, db, sf, cams, _ = _car_model(tmp_path_factory)
    names = res.image_names
    k = len(names) // 2
    _flip_frame(rec, names[k])
    bad = check_model(rec, db, names, SfMConfig(), source_frames=sf)
    err = _rotation_errors(bad, cams, sf)
    assert err.max() > 170.0 and np.median(err) < 1.0
    assert not bad.ok and names[k] in bad.weakest_link and bad.link_ratio < 0.05, (bad.reason, bad.link_ratio)
    assert "the model breaks between frames" in bad.reason


@pytest.mark.slow
@pytest.mark.parametrize("ends", [("last",), ("first", "last")])
def test_a_break_at_an_end_of_the_path_is_trimmed(tmp_path_factory, ends):
    """Issue 16 item 2: a bad end frame (here flipped; the last, or the first and the last) breaks
    the model at an end of the path: with ``trim_end_frames: 2`` those frames are cut and named,
    and the rest is kept and right; with the trim off (the default) the sequence fails."""
    res, rec, db, sf, cams, _ = _car_model(tmp_path_factory)
    names = res.image_names
    reg = [n for n, r in zip(names, res.registered, strict=True) if r]
    bad = [reg[0]] * ("first" in ends) + [reg[-1]]
    for n in bad:
        _flip_frame(rec, n)
    off = check_model(rec, db, names, SfMConfig(), source_frames=sf)
    assert not off.ok and "the model breaks between frames" in off.reason
    assert _rotation_errors(off, cams, sf).max() > 170.0  # the fault is real
    kept = check_model(rec, db, names, SfMConfig(trim_end_frames=2), source_frames=sf)
    assert kept.ok, kept.reason
    assert kept.trimmed == bad and all(not kept.registered[names.index(n)] for n in bad)
    assert kept.registered.sum() == res.registered.sum() - len(bad)
    assert _rotation_errors(kept, cams, sf).max() < 1.0


def test_trim_end_frames_is_checked(tmp_path):
    with pytest.raises(ValueError, match="trim_end_frames"):
        run_sfm(tmp_path, tmp_path / "sfm", None, SfMConfig(trim_end_frames=-1))


def test_invalid_input_raises_value_error(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        run_sfm(tmp_path / "nope", tmp_path / "w", None)
    one = tmp_path / "one"
    one.mkdir()
    seqio.write_rgb(one / "000000.png", np.zeros((40, 60, 3), np.uint8))
    with pytest.raises(ValueError, match="at least 2"):
        run_sfm(one, tmp_path / "w", None)
    seqio.write_rgb(one / "000001.png", np.zeros((40, 60, 3), np.uint8))
    with pytest.raises(ValueError, match="K: expected"):
        run_sfm(one, tmp_path / "w", np.eye(2))
    with pytest.raises(ValueError, match="mapper"):
        run_sfm(one, tmp_path / "w", None, SfMConfig(mapper="magic"))


@pytest.mark.parametrize("kind", ["grey", "gradient"])
def test_textureless_sequence_fails_with_a_reason(tmp_path, kind):
    """No texture: COLMAP finds nothing to match; run_sfm reports it, raises nothing."""
    H, W = 96, 128
    d = tmp_path / "frames"
    d.mkdir()
    for i in range(8):
        if kind == "grey":
            img = np.full((H, W, 3), 128, np.uint8)
        else:  # smooth gradient sliding across the frame, as a camera panning over a blank wall
            x = np.linspace(0.0, 1.0, W)[None, :] + 0.03 * i
            y = np.linspace(0.0, 1.0, H)[:, None]
            img = np.repeat(np.clip(50 + 120 * x + 40 * y, 0, 255).astype(np.uint8)[..., None], 3, -1)
        seqio.write_rgb(d / seqio.frame_name(i), img)
    log_path = tmp_path / "logs" / "rule.log"
    log_path.parent.mkdir()
    log_path.write_text("a line the workflow wrote before\n")
    res = run_sfm(d, tmp_path / "work", intrinsics_matrix(120, 120, 63.5, 47.5), SfMConfig(threads=2),
                  log_path=log_path)
    assert len(res.attempts) == 1 + len(SfMConfig().ladder)  # the fallback ladder tried every recipe
    assert all(a["status"] == "failed" for a in res.attempts)
    assert res.status == "failed" and not res.ok
    assert "texture" in res.reason
    assert res.registered.sum() == 0 and res.registered.shape == (8,)
    assert np.isnan(res.R).all()
    # COLMAP's own log is appended to the rule's log
    text = log_path.read_text()
    assert text.startswith("a line the workflow wrote before\n" + res.log)
    assert "Feature extraction" in res.log


def test_timeout_is_a_failed_sequence_not_an_exception(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    rng = np.random.default_rng(0)
    for i in range(4):
        seqio.write_rgb(d / seqio.frame_name(i), (rng.random((64, 64, 3)) * 255).astype(np.uint8))
    res = run_sfm(d, tmp_path / "work", None, SfMConfig(timeout_s=0.05))
    assert res.status == "failed" and "did not finish within" in res.reason


# ------------------------------------------------------------------------------------------------
# real photographs


@pytest.fixture(scope="module")
def temple(shared_data, tmp_path_factory):
    root = shared_data / "middlebury_templeSR"
    if not (root / "templeSR_par.txt").exists():
        pytest.skip(f"{root}/templeSR_par.txt not found")
    names, K, R, T = read_templeSR(root)
    images = tmp_path_factory.mktemp("temple") / "images"
    images.mkdir()
    for n in names:
        shutil.copy(root / n, images / n)
    C = camera_centre(R, T)
    radius = float(np.linalg.norm(C - C.mean(0), axis=1).mean())
    return images, K, R, T, radius


# templeSR is a set of photos, not a video: consecutive file names are not consecutive views, so
# the camera-step check does not apply (its ground truth has a step ratio of 5.0).
TEMPLE_CFG = dict(threads=1)


@pytest.fixture(scope="module")
def temple_global(temple, tmp_path_factory):
    images, K, _, _, _ = temple
    return run_sfm(images, tmp_path_factory.mktemp("temple_global"), K,
                   SfMConfig(mapper="global", **TEMPLE_CFG))


@pytest.mark.slow
@pytest.mark.shared_data
@pytest.mark.parametrize("mapper", ["global", "incremental"])
def test_templeSR_against_calibration(temple, temple_global, tmp_path, mapper):
    """Issue 7 target: >= 15/16 registered, median rotation error < 1 deg, centre error < 1% of the
    ring radius after Sim(3) alignment. Measured: global 16/16, 0.23 deg, 0.30%; incremental
    (relaxed options) 16/16, 0.26 deg, 0.33%; COLMAP's default incremental options 13/16."""
    images, K, R, T, radius = temple
    res = temple_global if mapper == "global" else run_sfm(images, tmp_path, K, SfMConfig(mapper=mapper,
                                                                                          **TEMPLE_CFG))
    assert res.ok, res.reason
    assert res.registered.sum() >= 15
    rot, centre, _ = pose_errors(res, R, T, radius)
    assert rot < 1.0 and centre < 0.01, (rot, centre)
    np.testing.assert_allclose(res.K, K)  # known intrinsics stay fixed, back in OpenCV convention
    assert res.mean_reprojection_error < 1.0
    assert res.points3D.shape[1] == 3 and len(res.points3D) > 500
    assert res.n_points3D[res.registered].min() > 21


@pytest.mark.slow
@pytest.mark.shared_data
def test_templeSR_few_registered_is_a_failure(temple, tmp_path):
    """3 real photos among blank frames: COLMAP registers few of them; the reason says so."""
    images, K, _, _, _ = temple
    d = tmp_path / "frames"
    d.mkdir()
    files = sorted(images.iterdir())
    for i, f in enumerate(files[:3]):
        shutil.copy(f, d / seqio.frame_name(i))
    blank = np.full((480, 640, 3), 90, np.uint8)
    for i in range(3, 10):
        seqio.write_rgb(d / seqio.frame_name(i), blank)
    res = run_sfm(d, tmp_path / "work", K, SfMConfig(**TEMPLE_CFG))
    assert res.status == "failed"
    assert res.registered.sum() <= 3
    assert "of 10 frames" in res.reason or "no model" in res.reason


@pytest.mark.slow
@pytest.mark.shared_data
def test_templeSR_estimated_intrinsics(temple, tmp_path):
    """Without calibration COLMAP estimates one focal; it holds the principal point at the image
    centre, so rotations carry a ~0.8 deg floor here (the true one is 17 px off-centre)."""
    images, K, R, T, radius = temple
    res = run_sfm(images, tmp_path, None, SfMConfig(**TEMPLE_CFG))
    assert res.ok, res.reason
    assert res.registered.sum() >= 15
    rot, centre, _ = pose_errors(res, R, T, radius)
    assert rot < 1.5 and centre < 0.01, (rot, centre)
    assert res.K[0, 0] == pytest.approx(K[0, 0], rel=0.03)
    assert res.K[0, 0] == res.K[1, 1] and res.K[0, 2] == pytest.approx(319.5)


# ------------------------------------------------------------------------------------------------
# synthetic car: accuracy against ground truth, determinism


@pytest.mark.slow
def test_synthetic_car_poses(tmp_path_factory):
    """Issue 3 target: >= 90% registered, median rotation error < 1 deg, median centre error < 1% of
    the path radius (after Sim(3)), from the mp4v video with known intrinsics."""
    res, sf, cams, meta, _ = synth_car_sfm(tmp_path_factory)
    assert res.ok, res.reason
    assert res.registered_fraction >= 0.9
    rot, centre, _ = pose_errors(res, cams["R"][sf], cams["T"][sf], meta["path_radius"])
    assert rot < 1.0 and centre < 0.01, (rot, centre)
    assert res.matching == "sequential" and res.n_models >= 1
    assert len(res.other_model_sizes) == res.n_models - 1
    assert res.step_ratio < 1.5 and res.points_per_image > 21


@pytest.mark.slow
def test_same_input_gives_identical_poses(tmp_path):
    """Seeded COLMAP with a fixed thread count: two runs give bit-identical cameras and points
    (with 2 threads; the global mapper itself runs single-threaded, see SfMConfig)."""
    synth = pytest.importorskip("vpdr.synth", reason="vpdr.synth (the generator) is not available")
    cfg = synth.SynthConfig(height=120, width=160, n_frames=(10, 10), arc_deg=(60.0, 60.0), gt_points=2000)
    synth.generate_sequence("car", 1, tmp_path / "seq", tmp_path / "gt", cfg, seed=0)
    K = seqio.read_intrinsics(tmp_path / "seq" / seqio.INTRINSICS)["K"]
    a, b = (run_sfm(tmp_path / "seq" / seqio.RGB_DIR, tmp_path / f"w{i}", K, SfMConfig(threads=2))
            for i in range(2))
    assert a.registered.sum() >= 8, a.reason
    np.testing.assert_array_equal(a.registered, b.registered)
    np.testing.assert_array_equal(a.R, b.R)
    np.testing.assert_array_equal(a.T, b.T)
    np.testing.assert_array_equal(a.points3D, b.points3D)


def test_a_colmap_abort_is_a_failed_sequence_not_a_dead_workflow(tmp_path):
    """COLMAP aborts (SIGABRT, e.g. glog CHECK failures or a failed vocabulary download) kill the
    process that runs it. A real abort of the real COLMAP child process, sent while it works, must
    come back as a failed sequence that names the signal; this process lives on."""
    import os
    import signal
    import threading
    import time

    d = tmp_path / "frames"
    d.mkdir()
    rng = np.random.default_rng(0)
    for i in range(30):  # noise frames: SIFT extraction and matching take seconds
        seqio.write_rgb(d / seqio.frame_name(i), (rng.random((240, 320, 3)) * 255).astype(np.uint8))
    work = tmp_path / "work"
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("res", run_sfm(d, work, None, SfMConfig(ladder=[]))))
    t.start()
    job = str(work / "sfm_job.json")
    child, deadline = None, time.monotonic() + 60
    while child is None and time.monotonic() < deadline and t.is_alive():
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                cmd = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
            except OSError:
                continue
            if b"vpdr.reconstruct.sfm" in cmd and job.encode() in cmd:
                child = int(pid)
                break
        time.sleep(0.05)
    assert child is not None, "the COLMAP child process was not seen"
    time.sleep(0.5)  # inside pycolmap by now
    os.kill(child, signal.SIGABRT)
    t.join(120)
    res = out["res"]
    assert res.status == "failed" and "SIGABRT" in res.reason, res.reason
    assert res.registered.sum() == 0


def test_longest_unbroken_run_cuts_at_breaks():
    # 6 registered frames, 5 pairs; pair 1 is a break (2 / 40), pair 3 has too few matches to count
    shared, inliers = np.array([30, 2, 25, 0, 20]), np.array([40, 40, 30, 5, 30])
    assert longest_unbroken_run(shared, inliers, 15, 0.2)[:2] == (2, 6)
    assert longest_unbroken_run(shared, inliers, 15, 0.2)[2].tolist() == [1]
    # no break: everything; breaks at both ends: the middle; equal runs: the earliest
    assert longest_unbroken_run(shared[[0, 2]], inliers[[0, 2]], 15, 0.2)[:2] == (0, 3)
    assert longest_unbroken_run(np.array([1, 30, 30, 1]), np.array([40, 40, 40, 40]), 15, 0.2)[:2] == (1, 4)
    assert longest_unbroken_run(np.array([30, 1, 30]), np.array([40, 40, 40]), 15, 0.2)[:2] == (0, 2)


# ------------------------------------------------------------------------------------------------
# the fallback ladder


def test_ladder_recipes_are_checked():
    with pytest.raises(ValueError, match=r"sfm.ladder\[0\].magic: unknown key"):
        run_sfm(".", ".", None, SfMConfig(ladder=[{"magic": 1}]))
    with pytest.raises(ValueError, match=r"ladder\[1\]: a recipe cannot hold a ladder"):
        run_sfm(".", ".", None, SfMConfig(ladder=[{"seed": 1}, {"ladder": []}]))
    with pytest.raises(ValueError, match=r"SfMConfig.mapper"):
        run_sfm(".", ".", None, SfMConfig(ladder=[{"mapper": "magic"}]))
    with pytest.raises(ValueError, match=r"ladder\[0\]: expected a non-empty mapping"):
        run_sfm(".", ".", None, SfMConfig(ladder=[{}]))


@pytest.mark.slow
def test_the_ladder_rescues_a_failed_sequence_and_the_report_lists_every_attempt(tmp_path):
    """A first recipe that cannot work (no image pair can reach 10^5 verified matches), a second
    that still cannot (the incremental mapper on the same empty database), a third that can: the
    sequence is reconstructed by the third, each attempt is recorded with its verdict, and the
    quality table shows all three. The kept cameras are checked against ground truth."""
    import pandas as pd

    from vpdr.reconstruct.dense import DenseConfig
    from vpdr.reconstruct.pipeline import assess_store, quality_report, reconstruct_rgb
    from vpdr.reconstruct.quality import QualityConfig

    synth = pytest.importorskip("vpdr.synth", reason="vpdr.synth (the generator) is not available")
    cfg = synth.SynthConfig(height=120, width=160, n_frames=(10, 10), arc_deg=(60.0, 60.0), gt_points=2000)
    synth.generate_sequence("car", 1, tmp_path / "seq", tmp_path / "gt", cfg, seed=0)
    intr = seqio.read_intrinsics(tmp_path / "seq" / seqio.INTRINSICS)
    frames = tmp_path / "frames"
    extract_frames(tmp_path / "seq" / seqio.VIDEO, frames / "images", intr,
                   FramesConfig(max_frames=None, select_sharpest=False), index_path=frames / "frames.parquet")
    sfm = SfMConfig(threads=2, min_num_inliers=100_000,
                    ladder=[{"mapper": "incremental"}, {"min_num_inliers": 15, "mapper": "global"}])
    log_path = tmp_path / "rule.log"
    q = reconstruct_rgb(frames, tmp_path / "s.zarr", tmp_path / "work", "car", "s", sfm, DenseConfig(),
                        log_path=log_path)
    assert "failure" not in q, q.get("failure")
    assert q["attempts"] == 3 and q["sfm_recipe"] == "min_num_inliers=15,mapper=global"
    a = q["sfm_attempts"]
    assert [x["status"] for x in a] == ["failed", "failed", "ok"]
    assert [x["recipe"] for x in a] == ["default", "mapper=incremental", "min_num_inliers=15,mapper=global"]
    assert "no model" in a[0]["reason"] and a[2]["reason"] == ""
    assert a[0]["registered"] == 0 and a[2]["registered"] >= 0.9 * a[2]["n_frames"] and all(x["time_s"] > 0 for x in a)
    # the kept model is the third attempt's, in its own folder; COLMAP's log holds all three runs
    assert (tmp_path / "work" / "attempt2" / "model").is_dir()
    assert "### vpdr: SfM attempt 3 of 3: min_num_inliers=15,mapper=global" in log_path.read_text()

    row = assess_store(tmp_path / "s.zarr", tmp_path / "s.json", QualityConfig(), "car", "s",
                       ground_truth=tmp_path / "gt")
    assert row["status"] == "ok", row["reason"]
    assert row["rot_err_med_deg"] < 1.0, row["rot_err_med_deg"]
    df = quality_report([tmp_path / "s.json"], tmp_path / "quality.csv")
    csv = pd.read_csv(tmp_path / "quality.csv")
    assert csv.loc[0, "attempts"] == 3 and df.loc[0, "attempts"] == 3
    log_cell = csv.loc[0, "attempt_log"]
    n = a[0]["n_frames"]
    assert log_cell.startswith(f"1. default: failed, 0/{n} registered (COLMAP returned no model")
    assert "2. mapper=incremental: failed" in log_cell and "3. min_num_inliers=15,mapper=global: ok" in log_cell
