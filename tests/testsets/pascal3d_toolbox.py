"""The Pascal3D+ toolbox's projection of CAD points (its ``project_3d.m``), step by step as the
MATLAB code does it, as the reference the converted (K, R, T) are checked against."""

from __future__ import annotations

import numpy as np


def toolbox_project(X, azimuth, elevation, theta, distance, focal, viewport, px, py) -> np.ndarray:
    """(N, 2) image positions (MATLAB pixel coordinates) of CAD points ``X`` (N, 3)."""
    a, e, th = np.deg2rad([azimuth, elevation, theta])
    centre = distance * np.array([np.cos(e) * np.sin(a), -np.cos(e) * np.cos(a), np.sin(e)])
    a, e = -a, -(np.pi / 2 - e)
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(e), -np.sin(e)], [0, np.sin(e), np.cos(e)]])
    rot = rx @ rz
    P = np.diag([viewport * focal, viewport * focal, -1.0]) @ np.hstack([rot, -(rot @ centre)[:, None]])
    x = P @ np.vstack([np.asarray(X, np.float64).T, np.ones(len(X))])
    x = x[:2] / x[2]
    x = (np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]) @ x).T
    x[:, 1] = -x[:, 1]
    return x + np.array([px, py])
