"""Single-image test set of unseen instances (the Pascal3D stand-in).

Each image shows an instance never used for training (split ``test``: its own seed streams) from a
random viewpoint (azimuth, elevation, distance) with a random focal length. The rendered image is
cropped around the object's mask box, enlarged by ``test_crop_margin`` and widened to the crop
aspect ``test_height / test_width``, and resized to ``(test_height, test_width)``. As in the paper
(P3P on keypoints), the ground-truth pose is re-expressed for the network's standard intrinsics
``K_std`` (focal ``test_focal``, centred principal point) by PnP on the mesh vertices' exact
projections in the crop; the residual (perspective cannot be matched exactly when the crop's
focal and principal point differ from K_std's) is reported per image.

Layout::

    <out>/images/000000.png     crops (test_height, test_width) RGB
    <out>/masks/000000.png      object masks of the crops (uint8, 255 = object)
    <out>/annotations.json      {"category", "K_std", "image_size", "images": [per image: file,
                                instance, K (= K_std), R, T (world-to-camera, canonical frame,
                                metres), bbox (mask box in the original image, x0 y0 x1 y1 at pixel
                                edges), crop_box, K_crop, R_true, T_true, pnp_reproj_err_px (RMS),
                                pnp_reproj_err_max_px, viewpoint], "instances": {id: meta}}
    <out>/instances/<id>/mesh.ply, points.ply
"""

from __future__ import annotations

import json
import logging
import sys

import cv2
import numpy as np
from tqdm import tqdm

from vpdr.data.crops import crop_and_resize, crop_box  # noqa: F401  (also re-exported: their old home)
from vpdr.geometry.camera import intrinsics_matrix, project
from vpdr.geometry.rotation import geodesic_angle, so3_exp
from vpdr.geometry.transform import look_at, transform_points
from vpdr.io import sequence as seqio
from vpdr.synth.config import SynthConfig
from vpdr.synth.generate import (
    atomic_dir,
    check_category,
    instance_meta,
    intrinsics_from_fov,
    make_instance_for,
    make_rng,
    write_instance_geometry,
)
from vpdr.synth.scene import build_scene

log = logging.getLogger(__name__)


def standard_intrinsics(cfg: SynthConfig) -> np.ndarray:
    """The network's K_std (3, 3): focal ``test_focal``, principal point at the crop centre."""
    return intrinsics_matrix(
        cfg.test_focal, cfg.test_focal, (cfg.test_width - 1) / 2.0, (cfg.test_height - 1) / 2.0
    )


def pose_for_intrinsics(
    X: np.ndarray, uv: np.ndarray, K_std: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World-to-camera pose whose projection with ``K_std`` best matches ``uv`` (PnP).

    SQPnP (global) followed by Levenberg-Marquardt refinement of the reprojection error.

    Args:
        X: (M, 3) points (canonical frame); uv: (M, 2) their pixel positions; K_std: (3, 3).

    Returns:
        R (3, 3), T (3,), per-point reprojection error (M,) in pixels.
    """
    if X.ndim != 2 or X.shape[1] != 3 or uv.shape != (len(X), 2):
        raise ValueError(f"X, uv: expected (M, 3), (M, 2), got {X.shape}, {uv.shape}")
    obj, img = X.astype(np.float64), uv.astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K_std, None, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        raise RuntimeError("solvePnP (SQPnP) failed")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K_std, None, rvec, tvec)
    R = so3_exp(rvec.reshape(3))
    T = tvec.reshape(3)
    uv_hat, _ = project(K_std, transform_points(R, T, obj))
    return R, T, np.linalg.norm(uv_hat - img, axis=1)


def _view_pose(target, dist, az, el, roll):
    a, e = np.deg2rad(az), np.deg2rad(el)
    eye = target + dist * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    R, T = look_at(eye, target)
    Rr = so3_exp(np.array([0.0, 0.0, roll]))
    return Rr @ R, Rr @ T


def _distance_for_crop_focal(inst, K, az, el, roll, target, f_crop, cfg: SynthConfig):
    """Camera distance at which the crop around the object has focal ``f_crop`` (pixels).

    The crop is scaled to the object's box, so its focal is ``test_width * dist / extent`` up to
    perspective: it depends on the distance (and the view), not on the rendering focal. Choosing
    the distance per view keeps every crop's focal near K_std's, so that re-expressing the pose
    for K_std by PnP leaves a small residual. A few fixed-point steps on the projected vertices.
    """
    dist = 2.0 * inst.size
    for _ in range(6):
        R, T = _view_pose(target, dist, az, el, roll)
        uv, _ = project(K, transform_points(R, T, inst.vertices))
        w, h = (uv.max(0) - uv.min(0) + 1.0) * cfg.test_crop_margin
        w = max(w, h / cfg.test_aspect)
        f_now = K[0, 0] * cfg.test_width / w
        dist *= f_crop / f_now
    return dist, *_view_pose(target, dist, az, el, roll)


def generate_testset(category: str, out_dir, cfg: SynthConfig, seed: int, n_images: int,
                     validation_instances: list[int] | None = None) -> None:
    """Render ``n_images`` cropped single images of ``cfg.test_instances`` unseen instances.

    Args:
        category: ``car`` or ``chair``.
        out_dir: folder to (re)write atomically; layout in the module docstring.
        cfg: generator settings (``test_*`` fields).
        seed: global seed; instances are disjoint from :func:`generate_sequence`'s.
        n_images: number of images (instances are used round-robin).
        validation_instances: instead of the test instances, the *training-split* instances of
            these sequence indices (e.g. the held-out sequences'), from views of their own streams:
            a validation set made the way the test set is, to choose settings without the test
            instances (ids ``val<index>``).
    """
    check_category(category)
    cfg.validate()
    if n_images < 0:
        raise ValueError(f"n_images: must be >= 0, got {n_images}")
    if validation_instances is not None:
        if not validation_instances:
            raise ValueError("validation_instances: expected at least one sequence index")
        instances = [make_instance_for(category, "train", int(i), seed, cfg.shape_ranges) for i in validation_instances]
        ids = [f"val{int(i):03d}" for i in validation_instances]
        splits = [("train", int(i)) for i in validation_instances]
        view_split = "validation_view"
    else:
        n_inst = min(cfg.test_instances, max(n_images, 1))
        instances = [make_instance_for(category, "test", i, seed, cfg.shape_ranges) for i in range(n_inst)]
        ids = [f"test{i:03d}" for i in range(n_inst)]
        splits = [("test", i) for i in range(n_inst)]
        view_split = "test_view"
    n_inst = len(instances)
    K_std = standard_intrinsics(cfg)
    Hr, Wr = cfg.test_render_height, cfg.test_render_width
    records = []
    with atomic_dir(out_dir) as tmp:
        (tmp / "images").mkdir()
        (tmp / "masks").mkdir()
        for i, inst in enumerate(instances):
            d = tmp / "instances" / ids[i]
            d.mkdir(parents=True)
            write_instance_geometry(inst, d, cfg.gt_points, make_rng(seed, category, *splits[i], "points"))
        for j in tqdm(range(n_images), desc=f"{category} test set", disable=not sys.stderr.isatty()):
            k = j % n_inst
            inst = instances[k]
            rng = make_rng(seed, category, view_split, j, "view")
            for _attempt in range(100):
                az = rng.uniform(0.0, 360.0)
                el = rng.uniform(*cfg.test_elevation_deg)
                fov = rng.uniform(*cfg.test_fov_deg)
                rho = float(np.exp(rng.uniform(*np.log(cfg.test_scale_jitter))))
                target = inst.centre + rng.normal(0.0, cfg.target_jitter * inst.size, 3)
                roll = np.deg2rad(rng.normal(0.0, cfg.roll_jitter_deg))
                K = intrinsics_from_fov(Wr, Hr, fov)
                dist, R, T = _distance_for_crop_focal(
                    inst, K, az, el, roll, target, rho * cfg.test_focal, cfg
                )
                lo, hi = inst.bbox  # cheap check before rendering: bounding box inside the image
                corners = np.stack(np.meshgrid(*zip(lo, hi, strict=True), indexing="ij"), -1).reshape(-1, 3)
                uvc, zc = project(K, transform_points(R, T, corners))
                if zc.min() <= 0 or uvc.min() < 1 or uvc[:, 0].max() > Wr - 2 or uvc[:, 1].max() > Hr - 2:
                    continue
                eye = -R.T @ T
                scene = build_scene(inst, cfg, rng, dist, float(eye[2]))
                out = scene.render(K, R, T, Hr, Wr, rng, cfg.rgb_noise_std)
                m = out["mask"]
                # the whole object in view (a truncated crop would not show the full shape)
                if m.sum() >= 100 and not (m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any()):
                    break
            else:
                raise RuntimeError(f"{category} test image {j}: no viewpoint showed the whole object")
            bb, box = crop_box(m, cfg.test_crop_margin, cfg.test_aspect)
            crop, K_crop = crop_and_resize(out["rgb"], box, (cfg.test_height, cfg.test_width), K)
            mcrop, _ = crop_and_resize(
                m.astype(np.uint8) * 255, box, (cfg.test_height, cfg.test_width), K, nearest=True
            )
            uv, _ = project(K_crop, transform_points(R, T, inst.vertices))
            R_std, T_std, err = pose_for_intrinsics(inst.vertices, uv, K_std)
            name = seqio.frame_name(j)
            seqio.write_rgb(tmp / "images" / name, crop)
            if not cv2.imwrite(str(tmp / "masks" / name), mcrop):
                raise OSError(f"{tmp / 'masks' / name}: could not write mask")
            records.append(
                {
                    "file": f"images/{name}",
                    "mask": f"masks/{name}",
                    "instance": ids[k],
                    "K": K_std.tolist(),
                    "R": R_std.tolist(),
                    "T": T_std.tolist(),
                    "bbox": bb.tolist(),
                    "crop_box": box.tolist(),
                    "K_crop": K_crop.tolist(),
                    "R_true": R.tolist(),
                    "T_true": T.tolist(),
                    "K_orig": K.tolist(),
                    "pnp_reproj_err_px": float(np.sqrt(np.mean(err**2))),
                    "pnp_reproj_err_max_px": float(err.max()),
                    "pnp_rotation_change_deg": float(np.rad2deg(geodesic_angle(R_std, R))),
                    "viewpoint": {
                        "azimuth_deg": float(az),
                        "elevation_deg": float(el),
                        "distance": float(dist),
                        "fov_deg": float(fov),
                        "crop_focal_ratio": float(K_crop[0, 0] / cfg.test_focal),
                    },
                }
            )
        errs = [r["pnp_reproj_err_px"] for r in records]
        if errs:
            log.info(
                "%s test set: %d images, PnP reprojection RMS median %.3f px, max %.3f px",
                category,
                len(records),
                float(np.median(errs)),
                float(np.max(errs)),
            )
        ann = {
            "category": category,
            "seed": int(seed),
            "K_std": K_std.tolist(),
            "image_size": [cfg.test_height, cfg.test_width],
            "pose_convention": "world-to-camera p_cam = R p_world + T, OpenCV axes; canonical frame, metres",
            "images": records,
            "instances": {ids[i]: instance_meta(inst) for i, inst in enumerate(instances)},
        }
        (tmp / "annotations.json").write_text(json.dumps(ann, indent=1) + "\n")
