"""Camera paths: hand-held walk-arounds and a fixed camera filming a turntable."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from vpdr.geometry.rotation import so3_exp
from vpdr.geometry.transform import look_at
from vpdr.synth.config import SynthConfig


def smooth_noise(rng: np.random.Generator, shape: tuple, frames: float, mode: str) -> np.ndarray:
    """Unit-variance Gaussian noise along axis 0, low-passed over about ``frames`` frames.

    A hand moves smoothly: frame-to-frame steps stay small while the path still wanders.
    """
    w = rng.normal(size=shape)
    if frames <= 0:
        return w
    # the filtered white noise has variance 1 / (2 sqrt(pi) sigma); rescale to unit variance
    return gaussian_filter1d(w, frames, axis=0, mode=mode) * np.sqrt(2.0 * np.sqrt(np.pi) * frames)


def walkaround(rng: np.random.Generator, cfg: SynthConfig, target: np.ndarray, size: float) -> dict:
    """A full or partial circle around ``target`` with slow elevation / radius changes and jitter.

    The start azimuth is uniform and the direction random, so every sequence's frames start from
    a different side of the object (each reconstruction then has its own arbitrary frame).

    Args:
        target: (3,) point the camera looks at (the object's bounding-box centre), metres.
        size: object size (bounding-box diagonal), metres; the radius is in these units.

    Returns:
        dict with ``R`` (N, 3, 3), ``T`` (N, 3) world-to-camera (OpenCV axes), ``eye`` (N, 3),
        ``azimuth_deg``, ``elevation_deg``, ``radius`` (N,) and the scalar path settings.
    """
    n = int(rng.integers(cfg.n_frames[0], cfg.n_frames[1] + 1))
    arc = float(rng.uniform(*cfg.arc_deg))
    if cfg.max_step_deg > 0:  # RGBD odometry loses track beyond ~8 deg between frames
        n = max(n, int(np.ceil(arc / cfg.max_step_deg)) + (0 if arc >= 360.0 - 1e-9 else 1))
    az0 = float(rng.uniform(0.0, 360.0))
    direction = int(rng.choice([-1, 1]))
    full = arc >= 360.0 - 1e-9
    t = np.arange(n) / (n if full else n - 1)  # a full circle must not repeat its first view
    az = np.deg2rad(az0 + direction * arc * t)
    el_mid = float(rng.uniform(*cfg.elevation_deg))
    el = np.deg2rad(
        el_mid
        + cfg.elevation_wobble_deg * np.sin(2 * np.pi * rng.uniform(0.5, 1.5) * t + rng.uniform(0, 2 * np.pi))
    )
    r0 = float(rng.uniform(*cfg.radius)) * size
    r = r0 * (
        1.0 + cfg.radius_wobble * np.sin(2 * np.pi * rng.uniform(0.5, 1.5) * t + rng.uniform(0, 2 * np.pi))
    )
    eye = target + r[:, None] * np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1)
    wrap = "wrap" if full else "nearest"
    eye = eye + smooth_noise(rng, (n, 3), cfg.jitter_frames, wrap) * cfg.position_jitter * r0
    eye[:, 2] = np.maximum(eye[:, 2], 0.05 * size)  # never below the floor
    tgt = target + smooth_noise(rng, (n, 3), cfg.jitter_frames, wrap) * cfg.target_jitter * size
    R, T = look_at(eye, tgt)
    # hand-held roll about the optical axis: R' = R_roll R keeps the camera centre
    roll = np.deg2rad(smooth_noise(rng, (n,), cfg.jitter_frames, wrap) * cfg.roll_jitter_deg)
    R_roll = so3_exp(np.stack([np.zeros(n), np.zeros(n), roll], 1))
    R = R_roll @ R
    T = (R_roll @ T[..., None])[..., 0]
    return {
        "R": R,
        "T": T,
        "eye": eye,
        "azimuth_deg": np.rad2deg(az),
        "elevation_deg": np.rad2deg(el),
        "radius": r,
        "n_frames": n,
        "arc_deg": arc,
        "start_azimuth_deg": az0,
        "direction": direction,
        "radius_mean": r0,
        "elevation_mean_deg": el_mid,
    }


def rot_z(theta: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations by ``theta`` (N,) radians about +z (counter-clockwise seen from above)."""
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros((len(theta), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


def turntable(rng: np.random.Generator, cfg: SynthConfig, target: np.ndarray, size: float) -> dict:
    """A camera on a tripod looking at ``target`` while the object turns about the vertical axis
    through ``target`` in equal steps (frame 0 unturned, so the room frame is the object's canonical
    frame at frame 0).

    The object's pose at frame i (canonical to room) is ``p_room = Rz(theta_i) (p - c) + c`` with
    ``c = target``; the camera pose relative to the object is then ``g_i = g_cam o M_i``:
    ``R_i = R_cam Rz(theta_i)``, ``T_i = R_cam (c - Rz(theta_i) c) + T_cam``. Seen from the object,
    the camera circles it at a constant elevation and distance, against the turn.

    Args:
        target: (3,) the object's bounding-box centre (look-at point and a point of the turn axis), metres.
        size: object size (bounding-box diagonal), metres; the radius is in these units.

    Returns:
        dict with ``R`` (N, 3, 3), ``T`` (N, 3) world-to-camera relative to the object's canonical
        frame (OpenCV axes), ``eye`` (N, 3) camera centres in that frame, ``azimuth_deg``,
        ``elevation_deg``, ``radius`` (N,) seen from the object; ``turn_deg`` (N,) the object's turn
        angles theta_i, ``object_R`` (N, 3, 3), ``object_t`` (N, 3) its poses in the room
        (``p_room = object_R p + object_t``); ``room_R`` (3, 3), ``room_T`` (3,), ``room_eye`` (3,)
        the fixed camera in the room; the scalar settings as :func:`walkaround`'s (``direction`` is
        that of the camera's azimuth about the object, against ``turn_direction``).
    """
    n = int(rng.integers(cfg.n_frames[0], cfg.n_frames[1] + 1))
    arc = float(rng.uniform(*cfg.turntable_arc_deg))
    full = arc >= 360.0 - 1e-9
    if cfg.max_step_deg > 0:  # the object's turn between frames is the camera's azimuth step seen from it
        n = max(n, int(np.ceil(arc / cfg.max_step_deg)) + (0 if full else 1))
    az0 = float(rng.uniform(0.0, 360.0))  # camera azimuth in the room
    turn_dir = int(rng.choice([-1, 1]))
    el = float(rng.uniform(*cfg.elevation_deg))
    r0 = float(rng.uniform(*cfg.radius)) * size
    t = np.arange(n) / (n if full else n - 1)  # a full turn must not repeat its first view
    theta = np.deg2rad(turn_dir * arc * t)
    target = np.asarray(target, np.float64)
    a, e = np.deg2rad(az0), np.deg2rad(el)
    room_eye = target + r0 * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    R_cam, T_cam = look_at(room_eye, target)
    Rz = rot_z(theta)
    object_t = target - Rz @ target  # p_room = Rz (p - c) + c
    R = R_cam @ Rz
    T = object_t @ R_cam.T + T_cam
    eye = (room_eye - object_t)[:, None, :] @ Rz  # rows: Rz^T (eye - t), the camera seen from the object
    return {
        "R": R,
        "T": T,
        "eye": eye[:, 0],
        "azimuth_deg": az0 - np.rad2deg(theta),
        "elevation_deg": np.full(n, el),
        "radius": np.full(n, r0),
        "turn_deg": np.rad2deg(theta),
        "object_R": Rz,
        "object_t": object_t,
        "room_R": R_cam,
        "room_T": T_cam,
        "room_eye": room_eye,
        "n_frames": n,
        "arc_deg": arc,
        "start_azimuth_deg": az0,
        "direction": -turn_dir,
        "turn_direction": turn_dir,
        "radius_mean": r0,
        "elevation_mean_deg": el,
    }
