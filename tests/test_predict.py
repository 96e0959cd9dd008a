"""``vpdr predict`` (subprocess, on a tiny checkpoint trained here) and vpdr.predict.predict_images:
the files hold exactly what the Python API returns, and bad inputs fail naming the file."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pandas as pd
import pytest
import torch
import yaml

from vpdr.cli import main
from vpdr.geometry import scale_intrinsics, transform_points
from vpdr.io import open_store
from vpdr.io.sequence import read_depth_png, read_rgb, write_rgb
from vpdr.models import ModelConfig
from vpdr.predict import SUMMARY_COLUMNS, predict_images, read_boxes
from vpdr.synth import SynthConfig, generate_sequence, write_oracle_store
from vpdr.train import load_model
from vpdr.train.__main__ import main as train_main

TINY = ModelConfig(height=30, width=40, base_width=8, hc_channels=16, vp_channels=(16, 16, 16),
                   depth_channels=(8, 8), pcl_width=32, n_support=64, pcl_points_train=(50, 200),
                   pcl_points_test=150)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A store (8 frames, 60x80), its GT cloud (the fused depth maps), stage-1 and stage-2 checkpoints."""
    root = tmp_path_factory.mktemp("predict")
    seq, gt = root / "seq", root / "gt"
    generate_sequence("chair", 0, seq, gt, SynthConfig(height=60, width=80, n_frames=(8, 8), max_step_deg=0.0,
                                                        gt_points=2000), seed=1)
    store = write_oracle_store(seq, gt, root / "chair" / "seq000.zarr", "chair", "seq000", "rgbd", seed=1)
    st = open_store(store)
    pts = []
    for i in range(len(st)):  # GT cloud: the store's depth maps fused in its world frame
        f = st.frame(i)
        v, u = np.nonzero(f["D"] > 0)
        cam = np.linalg.inv(f["K"]) @ np.stack([u, v, np.ones_like(u)]) * f["D"][v, u]
        pts.append((f["R"].T @ (cam - f["T"][:, None])).T[::7])
    cloud = root / "cloud.ply"
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.concatenate(pts)))
    o3d.io.write_point_cloud(str(cloud), pc)
    # trained through `python -m vpdr.train` (its main, in-process) from a config YAML
    config = root / "config.yaml"
    train = dict(steps=12, steps_stage2=6, batch_size=2, augment_warmup=6, checkpoint_every=100,
                 gt_points=256)
    config.write_text(yaml.safe_dump({"model": TINY.to_dict(), "train": train,
                                      "augment": {"probability": 0.5}}))
    threads = torch.get_num_threads()
    s1, s2 = root / "s1.pt", root / "s2.pt"
    assert train_main(["stage1", "--config", str(config), "--stores", str(store), "--out", str(s1),
                       "--threads", "1"]) == 0
    assert train_main(["stage2", "--config", str(config), "--stores", str(store), "--clouds", str(cloud),
                       "--stage1", str(s1), "--out", str(s2), "--threads", "1"]) == 0
    torch.set_num_threads(threads)
    assert load_model(s1, expect=TINY)[1]["step"] == 12 and load_model(s2)[1]["step"] == 6
    images = []
    for i in (0, 3):  # test images at 4x the network size, written as files
        im = cv2.resize(st.frame(i)["image"], (160, 120), interpolation=cv2.INTER_LINEAR)
        write_rgb(root / f"view{i}.png", im)
        images.append(im)
    return {"root": root, "store": store, "s1": s1, "s2": s2, "images": images, "K": st.frame(0)["K"]}


def vpdr_cli(*args, cwd=None):
    """Run the installed ``vpdr`` console script (``python -m vpdr.cli`` where it is not installed)."""
    script = Path(sys.executable).parent / "vpdr"
    exe = [str(script)] if script.exists() else [sys.executable, "-m", "vpdr.cli"]
    return subprocess.run([*exe, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_predict_images_outputs(tiny):
    model, ck = load_model(tiny["s2"])
    K = scale_intrinsics(tiny["K"], 2.0, 2.0)  # the 160x120 test images' intrinsics
    preds = predict_images(model, np.stack(tiny["images"]), K, tau=0.5, seed=0)
    assert len(preds) == 2
    M = TINY.n_support
    for p in preds:
        assert p["R"].shape == (3, 3) and np.allclose(p["R"] @ p["R"].T, np.eye(3), atol=1e-5)
        assert p["T"].shape == (3,) and p["sigma_R"] > 0 and p["sigma_T"] > 0
        assert p["depth"].shape == p["sigma_depth"].shape == (30, 40) and (p["depth"] > 0).all()
        assert p["image_size"] == (120, 160)
        # K_net: the 160x120 intrinsics at the network's 40x30 (quarter) resolution
        np.testing.assert_allclose(p["K_net"][0, 0], K[0, 0] / 4, rtol=1e-6)
        np.testing.assert_allclose(p["K_net"][0, 2], (K[0, 2] + 0.5) / 4 - 0.5, rtol=1e-6)
        # C_tau: the support points of mass >= tau / M, in both frames
        keep = p["delta"] >= 0.5 / M
        np.testing.assert_array_equal(p["cloud_global"], p["support_global"][keep])
        cam = transform_points(p["R"][None].astype(np.float64), p["T"][None].astype(np.float64),
                               p["cloud_global"][None].astype(np.float64))[0]
        np.testing.assert_allclose(p["cloud_camera"], cam, atol=1e-4)
        # P_hat in the camera frame lies on the predicted depth map: z = depth at its pixel
        P = p["partial_camera"].astype(np.float64)
        assert P.shape == (TINY.pcl_points_test, 3)
        uv = (p["K_net"] @ (P / P[:, 2:]).T).T[:, :2]
        u, v = np.round(uv).astype(int).T
        np.testing.assert_allclose(P[:, 2], p["depth"][v, u], rtol=1e-4)
    # deterministic given the seed; K None = the checkpoint's training intrinsics
    again = predict_images(model, tiny["images"], K, seed=0)
    np.testing.assert_array_equal(again[1]["cloud_camera"], preds[1]["cloud_camera"])
    dflt = predict_images(model, tiny["images"], None, K_default=np.array(ck["K_train"]))
    np.testing.assert_allclose(dflt[0]["K_net"], np.array(ck["K_train"]), atol=1e-5)
    with pytest.raises(ValueError, match=r"expected images \(N, H, W, 3\) uint8"):
        predict_images(model, np.zeros((2, 8, 8), np.uint8))
    with pytest.raises(ValueError, match=r"expected K \(N=2, 3, 3\)"):
        predict_images(model, tiny["images"], np.eye(3)[None])


def test_cli_writes_what_the_api_returns(tiny):
    out = tiny["root"] / "out"
    paths = [tiny["root"] / "view0.png", tiny["root"] / "view3.png"]
    r = vpdr_cli("predict", "--checkpoint", tiny["s2"], "--out", out, "--fuse", *paths)
    assert r.returncode == 0, r.stderr
    model, ck = load_model(tiny["s2"])
    preds = predict_images(model, tiny["images"], None, K_default=np.array(ck["K_train"]), seed=0)
    for stem, p in zip(("view0", "view3"), preds, strict=True):
        vp = json.loads((out / f"{stem}_viewpoint.json").read_text())
        np.testing.assert_allclose(np.array(vp["R"]), p["R"], atol=1e-6)
        np.testing.assert_allclose(np.array(vp["T"]), p["T"], atol=1e-6)
        assert vp["sigma_R"] == pytest.approx(p["sigma_R"]) and vp["sigma_T"] == pytest.approx(p["sigma_T"])
        assert vp["network_size"] == [30, 40] and vp["image_size"] == [120, 160]
        assert vp["depth_png_scale"] == 1000
        assert vp["meta"]["units"].startswith("metres")  # trained on a metric (RGBD) store
        # 16-bit PNGs: millimetres of network units, to the rounding (0.5 mm)
        d = read_depth_png(out / f"{stem}_depth.png")
        s = read_depth_png(out / f"{stem}_depth_sigma.png")
        assert d.shape == (30, 40)
        np.testing.assert_allclose(d, p["depth"], atol=5e-4 + 1e-6)
        np.testing.assert_allclose(s, p["sigma_depth"], atol=5e-4 + 1e-6)
        vis = cv2.imread(str(out / f"{stem}_depth_vis.png"))
        assert vis.shape == (30, 80, 3)
        cloud = np.asarray(o3d.io.read_point_cloud(str(out / f"{stem}_cloud.ply")).points)
        np.testing.assert_allclose(cloud, p["cloud_camera"], atol=1e-5)
        fused = np.asarray(o3d.io.read_point_cloud(str(out / f"{stem}_cloud_fused.ply")).points)
        np.testing.assert_allclose(fused, np.concatenate([p["cloud_camera"], p["partial_camera"]]), atol=1e-5)


def test_cli_stage1_checkpoint_writes_no_clouds(tiny, capsys):
    out = tiny["root"] / "out1"
    assert main(["predict", "--checkpoint", str(tiny["s1"]), "--out", str(out), "--focal", "200",
                 str(tiny["root"] / "view0.png")]) == 0
    assert sorted(f.name for f in out.iterdir()) == ["summary.csv", "summary.json", "view0_depth.png",
                                                     "view0_depth_sigma.png", "view0_depth_vis.png",
                                                     "view0_viewpoint.json"]
    assert np.isnan(pd.read_csv(out / "summary.csv")["n_cloud_points"].item())
    vp = json.loads((out / "view0_viewpoint.json").read_text())
    np.testing.assert_allclose(vp["K_net"][0][0], 200 / 4, rtol=1e-6)


def _fails(args, capsys) -> str:
    """Run the CLI in-process; it must return 2 and print one error line. Returns stderr."""
    capsys.readouterr()
    assert main([str(a) for a in args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vpdr predict: error: ") and err.count("\n") == 1
    return err


def test_cli_errors_name_the_file(tiny, tmp_path, capsys):
    ok = tiny["root"] / "view0.png"
    missing = tmp_path / "nope.png"
    # once as a real process: exit status 2, message on stderr, nothing written
    r = vpdr_cli("predict", "--checkpoint", tiny["s2"], "--out", tmp_path / "o1", ok, missing)
    assert r.returncode == 2 and f"{missing}: image not found" in r.stderr
    assert not (tmp_path / "o1").exists()
    broken = tmp_path / "broken.png"
    broken.write_bytes(ok.read_bytes()[:40])
    # no image could be predicted: exit status 1, the reason in one line and in the summary
    capsys.readouterr()
    assert main(["predict", "--checkpoint", str(tiny["s2"]), "--out", str(tmp_path / "o2"), str(broken)]) == 1
    err = capsys.readouterr().err
    assert f"none of the 1 image(s) could be predicted (reasons in {tmp_path / 'o2' / 'summary.csv'}); " \
           f"first: {broken}: unreadable image" in err
    assert pd.read_csv(tmp_path / "o2" / "summary.csv")["status"].tolist() == ["failed"]
    for args, msg in (([tmp_path / "empty"], f"{tmp_path / 'empty'}: folder holds no images"),
                      ([str(tmp_path / "*.tif")], f"{tmp_path / '*.tif'}: pattern matches no file"),
                      (["--boxes", tmp_path / "none.json", ok], f"{tmp_path / 'none.json'}: boxes file not found"),
                      (["--box", "5", "5", "1", "9", ok], "--box: box [5.0, 5.0, 1.0, 9.0]: expected x1 > x0"),
                      ([ok, tmp_path / "view0.jpg"], f"{ok} and {tmp_path / 'view0.jpg'} (predict them into")):
        (tmp_path / "empty").mkdir(exist_ok=True)
        (tmp_path / "view0.jpg").write_bytes(b"")
        err = _fails(["predict", "--checkpoint", tiny["s2"], "--out", tmp_path / "o8", *args], capsys)
        assert msg in err
    assert not (tmp_path / "o8").exists()
    err = _fails(["predict", "--checkpoint", tmp_path / "none.pt", "--out", tmp_path / "o3", ok], capsys)
    assert "none.pt: checkpoint not found" in err
    err = _fails(["predict", "--checkpoint", broken, "--out", tmp_path / "o3", ok], capsys)
    assert f"{broken}: not a readable vpdr checkpoint" in err
    cfg = tmp_path / "config.yaml"
    cfg.write_text("model:\n  height: 60\n  width: 80\n")
    ck = ["predict", "--checkpoint", tiny["s2"]]
    err = _fails([*ck, "--config", cfg, "--out", tmp_path / "o4", ok], capsys)
    assert f"{tiny['s2']}: checkpoint of another model config" in err and "height: 30 vs expected 60" in err
    cfg.write_text("model:\n  hieght: 60\n")
    err = _fails([*ck, "--config", cfg, "--out", tmp_path / "o5", ok], capsys)
    assert "model.hieght: unknown key" in err
    assert not any((tmp_path / f"o{i}").exists() for i in range(3, 6))
    # an image of another size than --intrinsics is skipped, the others go on
    intr = tmp_path / "intrinsics.json"
    intr.write_text(json.dumps({"width": 80, "height": 60, "fx": 70.0, "fy": 70.0, "cx": 39.5, "cy": 29.5}))
    small = tmp_path / "small.png"
    write_rgb(small, cv2.resize(tiny["images"][0], (80, 60), interpolation=cv2.INTER_AREA))
    assert main([str(a) for a in (*ck, "--intrinsics", intr, "--out", tmp_path / "o6", ok, small)]) == 0
    rows = pd.read_csv(tmp_path / "o6" / "summary.csv").set_index("name")
    assert rows.loc["view0", "reason"] == "image is 160x120 but the given intrinsics are for 80x60"
    assert rows.loc["small", "status"] == "ok" and (tmp_path / "o6" / "small_viewpoint.json").exists()
    assert not (tmp_path / "o6" / "view0_viewpoint.json").exists()
    # the config the checkpoint was trained with is accepted
    good = tmp_path / "good.yaml"
    good.write_text("model:\n" + "".join(f"  {k}: {json.dumps(v)}\n" for k, v in TINY.to_dict().items()))
    assert main([str(a) for a in (*ck, "--config", good, "--out", tmp_path / "o7", ok)]) == 0


def test_a_box_shows_the_network_the_object_crop(tmp_path):
    """predict_images(boxes=...) equals predicting on the object crop cut by vpdr.data.crops (as the
    training views are), with the crop's K; a NaN box is the whole image; --box takes corner coordinates."""
    from vpdr.data.crops import crop_frame, expand_box
    from vpdr.models import VpDRNet

    torch.manual_seed(0)
    model = VpDRNet(TINY).eval()
    rng = np.random.default_rng(0)
    images = rng.integers(0, 255, (2, 120, 160, 3), dtype=np.uint8)
    K = np.array([[150.0, 0, 79.5], [0, 150.0, 59.5], [0, 0, 1]])
    boxes = np.array([[40.5, 30.5, 100.5, 80.5], [np.nan] * 4])
    got = predict_images(model, images, K, boxes=boxes, crop_margin=1.2, completion=False)
    box = expand_box(boxes[0], 1.2, 30 / 40)
    c = crop_frame(images[0], K, box, (30, 40))
    ref = predict_images(model, c["image"][None], c["K"], completion=False)[0]
    whole = predict_images(model, images[1:], K, completion=False)[0]
    for k in ("R", "T", "depth", "K_net"):
        np.testing.assert_allclose(got[0][k], ref[k], atol=1e-6)
        np.testing.assert_allclose(got[1][k], whole[k], atol=1e-6)
    np.testing.assert_allclose(got[0]["crop_box"], box)
    np.testing.assert_allclose(got[1]["crop_box"], [-0.5, -0.5, 159.5, 119.5])
    with pytest.raises(ValueError, match="boxes"):
        predict_images(model, images, K, boxes=boxes[:1])


def test_cli_box_is_given_in_corner_coordinates(tiny, tmp_path):
    from vpdr.data.crops import expand_box
    from vpdr.io.sequence import read_rgb

    ok = tiny["root"] / "view0.png"
    h, w = read_rgb(ok).shape[:2]
    assert main(["predict", "--checkpoint", str(tiny["s2"]), "--box", "0", "0", str(w), str(h), "--out",
                 str(tmp_path), "-q", str(ok)]) == 0
    vp = json.loads((tmp_path / "view0_viewpoint.json").read_text())
    # the whole image as a box: its pixel edges -0.5 .. W - 0.5, enlarged by the checkpoint's margin
    np.testing.assert_allclose(vp["crop_box"], expand_box(np.array([-0.5, -0.5, w - 0.5, h - 0.5]), 1.1, 30 / 40))


def test_a_folder_is_predicted_in_batches_and_bad_images_are_skipped(tiny, tmp_path, capsys):
    """A folder (4 images, a truncated PNG, a text file) with a boxes CSV, in batches of 3: every
    good image's summary row and files are the single-image prediction of that image (to 1e-5),
    the corrupt image and the one whose box lies outside it are reported with the reason."""
    st = open_store(tiny["store"])
    folder = tmp_path / "photos"
    folder.mkdir()
    for name, i in (("a.png", 1), ("b.png", 2), ("c.jpg", 5), ("d.png", 6)):
        write_rgb(folder / name, cv2.resize(st.frame(i)["image"], (160, 120), interpolation=cv2.INTER_LINEAR))
    (folder / "corrupt.png").write_bytes((folder / "a.png").read_bytes()[:100])
    (folder / "notes.txt").write_text("not an image")
    boxes = tmp_path / "boxes.csv"
    boxes.write_text("image,x0,y0,x1,y1\na.png,20,10,140,110\nb,0,0,160,120\n# a comment\n"
                     "d.png,500,500,600,600\nghost.png,0,0,1,1\n")
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["predict", "--checkpoint", str(tiny["s2"]), "--out", str(out), "--boxes", str(boxes),
                 "--batch", "3", str(folder)]) == 0
    err = capsys.readouterr().err
    assert f"{folder / 'corrupt.png'}: unreadable image (not an image file, or truncated); skipped" in err
    assert "boxes given for 1 image(s) not among the inputs: ghost.png" in err
    assert "1 image(s) without a box are shown whole" in err and ": c.jpg" in err
    rows = pd.read_csv(out / "summary.csv")
    assert tuple(rows.columns) == SUMMARY_COLUMNS
    assert rows["name"].tolist() == ["a", "b", "c", "corrupt", "d"]  # sorted by file name
    assert rows["status"].tolist() == ["ok", "ok", "ok", "failed", "failed"]
    assert rows.loc[4, "reason"] == "box [500.0, 500.0, 600.0, 600.0] lies outside the 160x120 image"
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["n_images"], summary["n_predicted"], summary["n_failed"]) == (5, 3, 2)
    assert summary["rows"][3]["reason"] == rows.loc[3, "reason"]

    model, ck = load_model(tiny["s2"])
    margin = ck.get("input", {"crop_margin": 1.1})["crop_margin"]
    given = {"a": [20, 10, 140, 110], "b": [0, 0, 160, 120], "c": None}
    for (_, row), (name, box) in zip(rows.iloc[:3].iterrows(), given.items(), strict=True):
        image = read_rgb(folder / Path(row["image"]).name)
        one = predict_images(model, [image], None, K_default=np.array(ck["K_train"]), seed=0, crop_margin=margin,
                             boxes=None if box is None else np.array([box], float) - 0.5)[0]
        np.testing.assert_allclose([row[f"R{i}{j}"] for i in range(3) for j in range(3)], one["R"].ravel(), atol=1e-5)
        np.testing.assert_allclose([row["T_x"], row["T_y"], row["T_z"]], one["T"], atol=1e-5)
        np.testing.assert_allclose([row["sigma_R"], row["sigma_T"]], [one["sigma_R"], one["sigma_T"]], rtol=1e-5)
        np.testing.assert_allclose(row["depth_median"], np.median(one["depth"]), rtol=1e-5)
        np.testing.assert_allclose(row["sigma_depth_median"], np.median(one["sigma_depth"]), rtol=1e-5)
        assert row["n_cloud_points"] == len(one["cloud_camera"])
        # the cloud does not depend on the batch: the leave-out draw is the image's own
        cloud = np.asarray(o3d.io.read_point_cloud(str(out / f"{name}_cloud.ply")).points)
        np.testing.assert_allclose(cloud, one["cloud_camera"], atol=1e-5)
        vp = json.loads((out / f"{name}_viewpoint.json").read_text())
        np.testing.assert_allclose(vp["crop_box"], one["crop_box"], atol=1e-9)
        assert row["files"].split()[0] == f"{name}_viewpoint.json"
    assert np.isnan(rows.loc[2, "box_x0"]) and rows.loc[0, "box_x1"] == 140
    assert not list(out.glob("corrupt_*")) and not list(out.glob("d_*"))


def test_glob_and_json_boxes(tiny, tmp_path):
    """A quoted glob pattern and a JSON boxes file keyed by stem give the rows of --box per image."""
    out1, out2 = tmp_path / "glob", tmp_path / "one"
    boxes = tmp_path / "boxes.json"
    boxes.write_text(json.dumps({"view0": [10, 5, 150, 115]}))
    ck = ["predict", "--checkpoint", str(tiny["s2"]), "-q"]
    assert main([*ck, "--out", str(out1), "--boxes", str(boxes), str(tiny["root"] / "view*.png")]) == 0
    assert main([*ck, "--out", str(out2), "--box", "10", "5", "150", "115", str(tiny["root"] / "view0.png")]) == 0
    a = pd.read_csv(out1 / "summary.csv").set_index("name")
    b = pd.read_csv(out2 / "summary.csv").set_index("name")
    assert list(a.index) == ["view0", "view3"] and np.isnan(a.loc["view3", "box_x0"])
    cols = [c for c in SUMMARY_COLUMNS if c.startswith(("R", "T_", "sigma", "depth"))]
    np.testing.assert_allclose(a.loc["view0", cols].astype(float), b.loc["view0", cols].astype(float), atol=1e-5)


def test_read_boxes_reports_each_bad_entry(tmp_path):
    j = tmp_path / "b.json"
    j.write_text(json.dumps({"a.png": [0, 0, 10, 10], "b": [0, 0, 10], "c": [5, 0, 1, 10], "d": "x"}))
    boxes, errors = read_boxes(j)
    np.testing.assert_array_equal(boxes["a.png"], [0, 0, 10, 10])
    assert set(errors) == {"b", "c", "d"}
    assert "expected 4 finite numbers" in errors["b"] and "expected x1 > x0 and y1 > y0" in errors["c"]
    c = tmp_path / "b.csv"
    c.write_text("a,1,2,3,4\nb,1,2\na,1,2,3,5\ne,0,0,2,2\n")  # no header; a given twice
    boxes, errors = read_boxes(c)
    assert set(boxes) == {"e"} and "'a' given twice (line 1 and line 3)" in errors["a"]
    assert "line 2: expected 5 fields" in errors["b"]
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ValueError, match="bad.json: not valid JSON"):
        read_boxes(tmp_path / "bad.json")
    (tmp_path / "b.txt").write_text("")
    with pytest.raises(ValueError, match="must be .json or .csv"):
        read_boxes(tmp_path / "b.txt")
