"""Evaluate every method of one category on its test sets (section 5): the rows of the paper's
tables 1-3 and A and the depth curves of figure 4, as one JSON per category."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from scipy.stats import spearmanr

from vpdr.baselines.berhu import mc_dropout_depth
from vpdr.baselines.retrieval import ExemplarIndex
from vpdr.baselines.vpnet import VPNet
from vpdr.evaluate.predictions import network_inputs, vpdr_outputs, vpnet_outputs
from vpdr.evaluate.testsets import (
    TestSet,
    as_training_views,
    load_folder_testset,
    load_heldout_sequences,
    load_single_image,
)
from vpdr.geometry import transform_points
from vpdr.geometry.benchmark_cameras import pascal3d_azimuth
from vpdr.io import open_store
from vpdr.metrics import (
    absolute_pose_errors,
    average_precision,
    cumulative_rms,
    d_pcl,
    fit_global_similarity,
    relative_pose_errors,
    viou,
    zeta_scale,
)
from vpdr.metrics.pose import AVP_BINS, adjust_poses, average_viewpoint_precision, median_camera_distance
from vpdr.models import ModelConfig, VpDRNet
from vpdr.parallel import map_pieces

log = logging.getLogger(__name__)


@dataclass
class EvalConfig:
    """Options of the evaluation (config.yaml ``evaluate:``)."""

    frames_per_sequence: int = 50  # held-out-sequence protocol: random frames per test sequence (paper: 50-60)
    fit_fraction: float = 0.5  # single-image protocol: share of the images that fit T_G (the held-out annotated set)
    ap_rotation_deg: float = 30.0  # "accurate" when e_R < this (the paper: pi / 6)
    ap_centre: float = 0.25  # "accurate" when e_C < this x the median GT camera distance from the object
    tau: float = 0.5  # completed cloud C_tau keeps support points with delta_hat >= tau / M
    viou_resolution: int = 30  # VIoU grid (the paper: 30^3)
    mc_passes: int = 70  # BerHu-Net: MC-dropout passes for the depth variance (the paper: 70)
    max_points: int = 10000  # clouds are subsampled to this many points before the metrics
    threads: int = 1  # test images whose cloud metrics run at once (set from the rule's threads:)
    scheduler: str = ""  # dask.distributed scheduler address (tcp://host:8786) for the cloud metrics; "" = here
    testset_crop_margin: float = 1.1  # folder test sets (categories.<c>.testset): each annotated box is
    #   enlarged by this factor about its centre before its aspect is fixed (the synthetic test crops'
    #   synth.test_crop_margin; 1 = the paper's Pascal3D crops); an image without a box, or whose box is the
    #   whole image, is used whole
    testset_size: tuple[int, int] | None = None  # folder test sets: (height, width) of the crops in pixels;
    #   null = the network's input size


def _relative_pairs(group: np.ndarray) -> np.ndarray:
    """All pairs i < j (indices into the test images) within the same group."""
    pairs = []
    for g in np.unique(group):
        idx = np.flatnonzero(group == g)
        i, j = np.triu_indices(len(idx), k=1)
        pairs.append(np.stack([idx[i], idx[j]], 1))
    return np.concatenate(pairs) if pairs else np.zeros((0, 2), int)


def absolute_errors(ts: TestSet, R, T, metric: bool):
    """Per scored image (``ts.test``) e_R (deg) and e_C after T_G fitted on ``ts.fit`` (with a scale
    unless ``metric``). Returns (e_R, e_C, T_G)."""
    tg = fit_global_similarity(ts.R[ts.fit], ts.T[ts.fit], R[ts.fit], T[ts.fit], with_scale=not metric)
    t = ts.test
    return (*absolute_pose_errors(ts.R[t], ts.T[t], R[t], T[t], tg), tg)


def confidence_ap(ts: TestSet, e_R, e_C, conf_R, conf_C, cfg: EvalConfig) -> dict:
    """Do the confidences rank the answers? AP of the scored images (``ts.test``) ranked by
    ``conf_R`` / ``conf_C`` (N,), "accurate" being e_R < ``cfg.ap_rotation_deg`` and e_C <
    ``cfg.ap_centre`` x the median true camera distance; ``e_R``, ``e_C``: (ts.test.sum(),) as from
    :func:`absolute_errors`. Returns ``AP_eR``, ``AP_eC`` and ``accurate_R``, ``accurate_C``: the
    shares of accurate images, what a random ranking reaches on average; ``rho_R``, ``rho_C``: the
    Spearman correlation of the confidence with minus the error, 1 when the confidences put the
    errors in order, 0 on average for random ones. AP only sees which side of the threshold an
    answer is on, and where nearly every answer is accurate it has no room left; rho has."""
    t = ts.test
    acc_R = np.asarray(e_R) < cfg.ap_rotation_deg
    acc_C = np.asarray(e_C) < cfg.ap_centre * median_camera_distance(ts.R[t], ts.T[t])
    return {"AP_eR": average_precision(conf_R[t], acc_R), "AP_eC": average_precision(conf_C[t], acc_C),
            "accurate_R": float(acc_R.mean()), "accurate_C": float(acc_C.mean()),
            "rho_R": _rank_correlation(conf_R[t], -np.asarray(e_R)),
            "rho_C": _rank_correlation(conf_C[t], -np.asarray(e_C))}


def _rank_correlation(a, b) -> float:
    """Spearman's rho of two (N,) arrays; NaN where either is constant (no order to compare)."""
    if len(a) < 2 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def pose_metrics(ts: TestSet, R, T, conf_R, conf_C, metric: bool, cfg: EvalConfig) -> dict:
    """Table 1's columns for one method on one test set, and AVP (supp. B.2) for
    :data:`vpdr.metrics.pose.AVP_BINS` azimuth bins: the given boxes as detections ranked by
    ``conf_R``, Pascal3D+'s azimuth of the GT and of the T_G-adjusted predicted rotations."""
    e_R, e_C, tg = absolute_errors(ts, R, T, metric)
    t = ts.test
    az_gt, az_pred = pascal3d_azimuth(ts.R[t]), pascal3d_azimuth(adjust_poses(R[t], T[t], tg)[0])
    pairs = _relative_pairs(ts.group[t])
    e_Rr, e_Tr = relative_pose_errors(ts.R[t], ts.T[t], R[t], T[t], pairs=pairs)
    ap = confidence_ap(ts, e_R, e_C, conf_R, conf_C, cfg)
    return {
        "e_R": float(np.median(e_R)), "e_C": float(np.median(e_C)),
        "e_R_rel": float(np.median(e_Rr)), "e_T_rel": float(np.median(e_Tr)),
        "AP_eR": ap["AP_eR"], "AP_eC": ap["AP_eC"], "accurate_R": ap["accurate_R"], "accurate_C": ap["accurate_C"],
        **{f"AVP_{n}": average_viewpoint_precision(conf_R[t], az_gt, az_pred, n) for n in AVP_BINS},
        "n_images": int(t.sum()), "s_G": float(tg.s_G),
    }


def _subsample(P: np.ndarray, n: int, rng) -> np.ndarray:
    return P if len(P) <= n else P[rng.choice(len(P), n, replace=False)]


def cloud_metrics(gt_cam: list[np.ndarray], pred_cam: list[np.ndarray], metric: bool, cfg: EvalConfig,
                  rng) -> dict:
    """mVIoU and mD_pcl over test images; clouds in each test camera's frame (supp. B.4).

    SfM-trained predictions are rescaled by zeta (centroid alignment); metric ones are not.
    """
    pieces = []
    for C, Ch in zip(gt_cam, pred_cam, strict=True):
        # subsample here, in image order, so that the draws do not depend on the workers
        pieces.append((_subsample(C, cfg.max_points, rng), _subsample(Ch, cfg.max_points, rng), metric,
                       cfg.viou_resolution))
    vs, ds = zip(*map_pieces(_image_cloud_metrics, pieces, cfg.threads, cfg.scheduler), strict=True) \
        if pieces else ((), ())
    return {"mVIoU": float(np.mean(vs)), "mD_pcl": float(np.nanmean(ds)), "n_images": len(vs)}


def _image_cloud_metrics(piece) -> tuple[float, float]:
    """(VIoU, D_pcl) of one test image: ``piece`` = (GT (N, 3), predicted (M, 3), metric, resolution)."""
    C, Ch, metric, resolution = piece
    if len(Ch) == 0:
        return 0.0, float("nan")
    if not metric:
        Ch = zeta_scale(C, Ch) * Ch
    return viou(C, Ch, resolution), d_pcl(C, Ch)


def _to_camera(P_global: np.ndarray, R: np.ndarray, T: np.ndarray) -> np.ndarray:
    return transform_points(R, T, P_global[None])[0]


def load_vpdr(path) -> VpDRNet:
    """A VpDR-Net checkpoint (any stage or ablation) as a network in eval mode."""
    from vpdr.train import load_model

    return load_model(path)[0].eval()


def sigmas_trained(checkpoint: dict) -> bool:
    """Whether a VpDR-Net checkpoint's sigma_R / sigma_T were trained, so rank its answers (AP).

    False for ``train.prob: false`` (the paper's NoProb, scored with random confidences instead);
    checkpoints written before stage 1 recorded ``prob`` count as trained.
    """
    return checkpoint.get("prob", True) is not False


def load_vpnet(path) -> VPNet:
    """A VPNet checkpoint (aligned or supervised) in eval mode."""
    from vpdr.train import load_checkpoint

    ck = load_checkpoint(path)
    # the checkpoint holds every weight: no ImageNet trunk weights to read first
    net = VPNet(ModelConfig.from_dict(ck["model_config"]), n_bins=int(ck.get("n_bins", 24)), load_pretrained=False,
                head=ck.get("vpnet_head", "linear"), frame=ck.get("vpnet_frame"))  # older: linear, camera
    net.load_state_dict(ck["model"])
    return net.eval()


def _exemplars(stores, clouds, per_store: int, rng, views: dict | None = None, size=None):
    """Training frames with their sequence's fused cloud in the frame's camera (sequence units).

    With object-centred views (``views["object_crop"]``) the frames are cut as the training views
    were (the cloud's box, ``views["crop_margin"]``, centred) to ``size`` (h, w).
    """
    from vpdr.data.crops import cloud_boxes, crop_frame, expand_box, whole_image_box
    from vpdr.reconstruct.fuse import read_ply

    images, cams = [], []
    for s, c in zip(stores, clouds, strict=True):
        st = open_store(s)
        cloud = read_ply(c)
        for f in np.sort(rng.choice(len(st), min(per_store, len(st)), replace=False)):
            fr = st.frame(int(f))
            image = fr["image"]
            if views and views["object_crop"]:
                box = cloud_boxes(cloud, fr["K"][None], fr["R"][None], fr["T"][None], image.shape[:2])[0]
                box = whole_image_box(image.shape[:2]) if np.isnan(box).any() else box
                image = crop_frame(image, fr["K"], expand_box(box, views["crop_margin"], size[0] / size[1]),
                                   size)["image"]
            images.append(image)
            cams.append(transform_points(fr["R"], fr["T"], _subsample(cloud, 5000, rng)[None])[0])
    return images, cams


def checkpoint_views(checkpoints: dict) -> dict:
    """The training views the checkpoints record (``ck["input"]``, :func:`vpdr.train.stage1.input_views`;
    older checkpoints: whole frames). Test images must be cut the same way, so all must agree.

    Returns:
        ``{"object_crop": bool, "crop_margin": float}``.
    """
    from vpdr.train import load_checkpoint

    views = {k: load_checkpoint(p).get("input", {"object_crop": False, "crop_margin": 1.0})
             for k, p in checkpoints.items()}
    cut = {k: (bool(v["object_crop"]), float(v["crop_margin"]) if v["object_crop"] else None)
           for k, v in views.items()}
    if len(set(cut.values())) > 1:
        raise ValueError(f"the checkpoints were trained on different views ((object_crop, crop_margin)): {cut}")
    return next(iter(views.values())) if views else {"object_crop": False, "crop_margin": 1.0}


def evaluate_category(category: str, modality: str, cfg: EvalConfig, seed: int, checkpoints: dict,
                      testset_dir=None, heldout_sequences=(), heldout_ground_truth=(),
                      train_stores=(), train_clouds=(), folder_testset=None) -> dict:
    """All rows of one category.

    Args:
        checkpoints: method name -> checkpoint path. VpDR-Net variants are ``vpdr`` (stage 2),
            ``noprob``, ``nodepth``, ``noaug`` (stage 1), ``chamfer`` (stage 2); baselines
            ``vpnet_aligned``, ``vpnet_supervised``, ``berhu``. Missing ones are skipped.
        testset_dir: the single-image test set (synthetic data), or None.
        heldout_sequences, heldout_ground_truth: folders of the held-out sequences and their GT.
        train_stores, train_clouds: training stores and fused clouds (exemplars for retrieval).
        folder_testset: a user's single-image test set folder (plain, Pascal3D+ or CO3D;
            :func:`vpdr.evaluate.testsets.load_folder_testset`), or None. Its images that cannot be
            used are listed in the result's ``testset_errors``; the others are scored. Besides the
            pose rows it gets completion rows on its scored images that have a cloud.
    """
    rng = np.random.default_rng(seed)
    metric = modality == "rgbd"
    testsets = []
    if testset_dir is not None:
        testsets.append(load_single_image(testset_dir, cfg.fit_fraction))
    if len(heldout_sequences):
        testsets.append(load_heldout_sequences(heldout_sequences, heldout_ground_truth, cfg.frames_per_sequence,
                                               seed))
    out = {"category": category, "modality": modality, "posest": [], "ablation": [], "completion": [],
           "depth": []}
    from vpdr.train import load_model  # here: vpdr.train imports this module's package

    loaded = {k: load_model(v) for k, v in checkpoints.items()
              if k in ("vpdr", "noprob", "nodepth", "noaug", "chamfer")}
    vp_models = {k: m for k, (m, _) in loaded.items()}
    # NoProb, and any variant trained with train.prob: false: its sigma heads met no loss
    random_conf = {k for k, (_, ck) in loaded.items() if k == "noprob" or not sigmas_trained(ck)}
    untrained_cfg = (vp_models.get("vpdr") or next(iter(vp_models.values()))).config if vp_models else ModelConfig()
    views = checkpoint_views(checkpoints)
    size = (untrained_cfg.height, untrained_cfg.width)
    testsets = [as_training_views(ts, views, *size) for ts in testsets]
    folder_ts = None
    if folder_testset is not None:  # crops of the network's size unless evaluate.testset_size says otherwise
        folder_ts = load_folder_testset(folder_testset, cfg.fit_fraction, tuple(cfg.testset_size or size),
                                        cfg.testset_crop_margin, category=category, cloud_points=cfg.max_points)
        for e in folder_ts.errors:
            log.warning("test set: %s", e)
        log.info("folder test set %s: %d images (%d scored), %d problems", folder_testset, len(folder_ts),
                 int(folder_ts.test.sum()), len(folder_ts.errors))
        out["testset_errors"] = folder_ts.errors
        testsets.insert(0, folder_ts)
    torch.manual_seed(seed)
    vp_models["untrained"] = VpDRNet(untrained_cfg).eval()
    for ts in testsets:
        preds = {k: vpdr_outputs(m, ts.images, ts.K, seed=seed, with_clouds=k in ("vpdr", "chamfer"))
                 for k, m in vp_models.items()}
        rand = rng.uniform(size=len(ts))
        rows = []
        ts_metric = metric and ts.units == "metres"  # a Pascal3D+ / CO3D test set: T_G with a scale
        for k, p in preds.items():
            confR, confC = (-p["sigma_R"], -p["sigma_T"]) if k not in random_conf else (rand, rand)
            rows.append((k, pose_metrics(ts, p["R"], p["T"], confR, confC, ts_metric, cfg)))
        for k in ("vpnet_aligned", "vpnet_supervised"):
            if k in checkpoints:
                p = vpnet_outputs(load_vpnet(checkpoints[k]), ts.images, ts.K)
                rows.append((k, pose_metrics(ts, p["R"], p["T"], p["confidence"], p["confidence"], ts_metric,
                                             cfg)))
        names = {"vpdr": ("unsupervised", "VpDR-Net"), "untrained": ("none", "VpDR-Net untrained"),
                 "vpnet_aligned": ("unsupervised", "VPNet + aligned"),
                 "vpnet_supervised": ("fully supervised", "VPNet")}
        abl = {"vpdr": "VpDR-Net", "noprob": "VpDR-Net-NoProb", "nodepth": "VpDR-Net-NoDepth",
               "noaug": "VpDR-Net-NoAug"}
        for k, m in rows:
            base = {"class": category, "test_set": ts.name}
            if k in names:
                out["posest"].append({**base, "supervision": names[k][0], "method": names[k][1], **m})
            if k in abl:
                out["ablation"].append({**base, "method": abl[k], **m})
        if ts.name == "heldout-sequences":
            out["completion"] += _completion_rows(category, ts, preds, metric, cfg, rng, train_stores,
                                                  train_clouds, views, size)
            if metric and "vpdr" in preds:
                out["depth"] += _depth_rows(category, ts, preds["vpdr"], checkpoints.get("berhu"), cfg, rng)
        elif ts is folder_ts:
            idx = np.flatnonzero(ts.test & np.array([len(ts.clouds[i]) > 0 for i in ts.instance], bool))
            if len(idx):
                out["completion"] += _completion_rows(
                    category, _subset(ts, idx), {k: {a: v[idx] for a, v in p.items()} for k, p in preds.items()},
                    ts_metric, cfg, rng, train_stores, train_clouds, views, size)
    return out


def _subset(ts: TestSet, idx: np.ndarray) -> TestSet:
    """The images ``idx`` of ``ts`` (all of them scored)."""
    per_image = {k: getattr(ts, k)[idx] for k in ("images", "K", "R", "T", "instance", "masks", "depth", "group")
                 if getattr(ts, k) is not None}
    return replace(ts, **per_image, fit=np.ones(len(idx), bool), test=np.ones(len(idx), bool))


def _completion_rows(category, ts: TestSet, preds, metric, cfg, rng, train_stores, train_clouds, views=None,
                     size=None) -> list:
    gt_cam = [_to_camera(ts.clouds[ts.instance[i]], ts.R[i], ts.T[i]) for i in range(len(ts))]
    methods: dict[str, list] = {}
    if len(train_stores):
        images, cams = _exemplars(train_stores, train_clouds, 20, rng, views, size)
        if len(images) >= 2:
            idx = ExemplarIndex(images).query(list(ts.images))
            methods["Aubry et al. (retrieval)"] = [cams[j] for j in idx]
    for key, label in (("vpdr", "VpDR-Net"), ("chamfer", "VpDR-Net-Chamfer")):
        p = preds.get(key)
        if p is None or "S" not in p:
            continue
        M = p["S"].shape[1]
        support = [_to_camera(p["S"][i], p["R"][i], p["T"][i]) for i in range(len(ts))]
        if key == "chamfer":  # no occupancy masses: the raw support points
            methods[label] = support
            continue
        keep = [p["delta"][i] >= cfg.tau / M for i in range(len(ts))]
        partial = [_to_camera(p["P_global"][i], p["R"][i], p["T"][i]) for i in range(len(ts))]
        completed = [s[k] for s, k in zip(support, keep, strict=True)]
        methods["VpDR-Net-P_f"] = partial
        methods["VpDR-Net-S"] = support
        methods["VpDR-Net"] = completed
        methods["VpDR-Net-Fuse"] = [np.concatenate([c, q]) for c, q in zip(completed, partial, strict=True)]
    return [{"class": category, "test_set": ts.name, "method": name,
             **cloud_metrics(gt_cam, clouds, metric, cfg, rng)} for name, clouds in methods.items()]


def _depth_rows(category, ts: TestSet, p, berhu_ckpt, cfg, rng) -> list:
    """Cumulative RMS curves (figure 4): VpDR-Net, -Rand, BerHu-Net, -Rand; object pixels."""
    import cv2

    h, w = p["depth"].shape[1:]
    gt = np.stack([cv2.resize(d, (w, h), interpolation=cv2.INTER_NEAREST) for d in ts.depth])
    mask = np.stack([cv2.resize(m.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
                     for m in ts.masks]) & (gt > 0)
    curves = {"VpDR-Net": (p["depth"], -p["sigma_depth"])}
    curves["VpDR-Net-Rand"] = (p["depth"], rng.uniform(size=gt.shape))
    if berhu_ckpt is not None:
        model = load_vpdr(berhu_ckpt)
        x, _ = network_inputs(ts.images, ts.K, model.config.height, model.config.width)
        d, conf = mc_dropout_depth(model, x, passes=cfg.mc_passes)
        curves["BerHu-Net"] = (d.numpy(), conf.numpy())
        curves["BerHu-Net-Rand"] = (d.numpy(), rng.uniform(size=gt.shape))
    rows = []
    for name, (d, conf) in curves.items():
        err = (d - gt)[mask]
        for ranking, key, desc in (("gt_depth", gt[mask], False), ("confidence", conf[mask], True)):
            frac, rms = cumulative_rms(err, key, descending=desc, n_points=50)
            rows += [{"class": category, "method": name, "ranking": ranking, "fraction": float(f),
                      "rms": float(r)} for f, r in zip(frac, rms, strict=True)]
    return rows


def write_json(path, result: dict) -> None:
    Path(path).write_text(json.dumps(result, indent=1) + "\n")
