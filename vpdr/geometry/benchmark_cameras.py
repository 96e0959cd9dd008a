"""Camera conventions of two public benchmarks, converted to and from the project's.

The project's camera is ``K`` (OpenCV pixel centres at integer coordinates) and a world-to-camera
pose ``(R, T)``, ``p_cam = R p_world + T``, OpenCV axes (x right, y down, z forward).

**Pascal3D+** (``Annotations/<class>_pascal/*.mat``, ``record.objects(k).viewpoint``): the camera
sits at ``C = d (cos e sin a, -cos e cos a, sin e)`` in the CAD model's frame (z up), looks at the
model's origin, is turned by ``theta`` about its optical axis, and projects with focal
``viewport * focal`` pixels onto the principal point ``(px, py)``. This is the toolbox's
``project_3d.m`` written as a pinhole camera: its rotation ``Rx(-(pi/2 - e)) Rz(-a)`` maps the
world into a camera that looks along -z with y up; the 2-D rotation by ``theta`` of the projected
points is a rotation about that camera's z axis, and the toolbox's ``y -> -y`` flip and the
division by ``-z`` together are the change to OpenCV axes ``diag(1, -1, -1)``. Angles are in
degrees; ``(px, py)`` and the boxes are in the toolbox's MATLAB image coordinates (pixel centres at
1, 2, ...), one pixel more than OpenCV's.

**PyTorch3D / CO3D** (``frame_annotations.jgz`` ``viewpoint``): row vectors
``X_cam = X_world @ R + T`` with camera axes x left, y up, z forward, and focal length and
principal point in NDC: ``ndc_isotropic`` (CO3Dv2, PyTorch3D >= 0.5: the shorter image side spans
[-1, 1]) or ``ndc_norm_image_bounds`` (CO3D v1: each side spans [-1, 1]); +x points left and +y up
in NDC, so ``u = W/2 - x_ndc * s``. NDC +-1 are the image's *edges* (PyTorch3D's rasteriser puts
pixel ``i``'s centre at ``1 - (2 i + 1) / W``), so PyTorch3D's screen coordinates have pixel centres
at +0.5, like COLMAP's; the conversion subtracts that half pixel (PyTorch3D's own
``opencv_from_cameras_projection`` does not).

Functions are named ``<from>_to_<to>`` and work on one camera (no batch dimension) in float64.
"""

from __future__ import annotations

import numpy as np

from vpdr.geometry.camera import colmap_to_opencv_intrinsics, intrinsics_matrix, opencv_to_colmap_intrinsics

# OpenCV camera axes from the toolbox's (x right, y up, z backward): y and z flipped.
_FLIP_YZ = np.diag([1.0, -1.0, -1.0])
# PyTorch3D camera axes (x left, y up, z forward) <-> OpenCV: x and y flipped (its own inverse).
_FLIP_XY = np.diag([-1.0, -1.0, 1.0])
NDC_FORMATS = ("ndc_isotropic", "ndc_norm_image_bounds")


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _pascal3d_view_rotation(a: float, e: float) -> np.ndarray:
    """The toolbox's world -> (looks along -z, y up) camera rotation for azimuth a, elevation e (rad)."""
    return _rot_x(-(np.pi / 2 - e)) @ _rot_z(-a)


def pascal3d_viewpoint_to_opencv(azimuth: float, elevation: float, theta: float, distance: float,
                                 focal: float, viewport: float, px: float, py: float):
    """One Pascal3D+ ``viewpoint`` as a pinhole camera (K, R, T) in the CAD model's frame.

    Args:
        azimuth, elevation, theta: degrees; distance: CAD units (> 0: 0 means "no continuous
            viewpoint" in Pascal3D+); focal, viewport: the focal length is their product (pixels);
            px, py: principal point, MATLAB pixel coordinates (first pixel's centre at 1).

    Returns:
        K (3, 3) OpenCV pixel centres, R (3, 3), T (3,) world-to-camera (CAD units); the model's
        origin projects onto the principal point.
    """
    if not distance > 0:
        raise ValueError(f"distance: must be > 0 (0 marks an object without a continuous viewpoint), got {distance}")
    a, e, th = np.deg2rad([azimuth, elevation, theta])
    C = distance * np.array([np.cos(e) * np.sin(a), -np.cos(e) * np.cos(a), np.sin(e)])
    R = _FLIP_YZ @ _rot_z(th) @ _pascal3d_view_rotation(a, e)
    f = float(viewport) * float(focal)
    return intrinsics_matrix(f, f, float(px) - 1.0, float(py) - 1.0), R, -R @ C


def opencv_to_pascal3d_viewpoint(K, R, T) -> dict:
    """The Pascal3D+ viewpoint nearest to a pinhole camera (K, R, T) (the CAD model's frame).

    Pascal3D+ cameras look at the model's origin; one whose optical axis misses it cannot be written
    exactly. The viewpoint keeps the camera centre and where the origin appears in the image (the
    principal point), and turns the optical axis onto the origin; ``axis_offset_deg`` is that turn
    (0 when the camera is exactly representable, and then
    :func:`pascal3d_viewpoint_to_opencv` returns (K, R, T) again).

    Args:
        K: (3, 3) with fx == fy and no skew; R: (3, 3), T: (3,) world-to-camera, the origin in front.

    Returns:
        dict azimuth, elevation, theta (degrees, azimuth in [0, 360)), distance, focal (1),
        viewport (fx), px, py (MATLAB coordinates), axis_offset_deg.
    """
    K, R, T = (np.asarray(x, np.float64) for x in (K, R, T))
    if K.shape != (3, 3) or R.shape != (3, 3) or T.shape != (3,):
        raise ValueError(f"K, R, T: expected (3, 3), (3, 3), (3,), got {K.shape}, {R.shape}, {T.shape}")
    if abs(K[0, 0] - K[1, 1]) > 1e-9 * abs(K[0, 0]) or abs(K[0, 1]) > 1e-12:
        raise ValueError(f"K: Pascal3D+ cameras have square pixels and no skew, got fx {K[0, 0]}, fy {K[1, 1]}, "
                         f"skew {K[0, 1]}")
    if not T[2] > 0:
        raise ValueError(f"T: the model's origin must lie in front of the camera (T_z > 0), got {T[2]}")
    C = -R.T @ T
    d = float(np.linalg.norm(C))
    a = np.arctan2(C[0], -C[1])
    e = np.arctan2(C[2], np.hypot(C[0], C[1]))
    M = _FLIP_YZ @ R @ _pascal3d_view_rotation(a, e).T  # = Rz(theta) when representable
    th = np.arctan2(M[1, 0] - M[0, 1], M[0, 0] + M[1, 1])  # nearest rotation about z
    axis, to_origin = R[2], -C / d  # optical axis and direction to the origin, world frame
    offset = np.rad2deg(np.arctan2(np.linalg.norm(np.cross(axis, to_origin)), axis @ to_origin))
    uv = K @ T / T[2]  # where the origin appears
    return {"azimuth": float(np.rad2deg(a) % 360.0), "elevation": float(np.rad2deg(e)), "theta": float(np.rad2deg(th)),
            "distance": d, "focal": 1.0, "viewport": float(K[0, 0]), "px": float(uv[0] + 1.0),
            "py": float(uv[1] + 1.0), "axis_offset_deg": float(offset)}


def pascal3d_azimuth(R) -> np.ndarray:
    """Azimuth (degrees, [0, 360)) of the viewing direction as Pascal3D+ defines it.

    The direction from the object to the camera is ``-R[2]`` (the optical axis reversed) in the
    world frame; with z up, ``azimuth = atan2(v_x, -v_y)`` (0: camera on the -y side). Uses the
    rotation only, so it also applies to cameras whose axis misses the origin.

    Args:
        R: (..., 3, 3) world-to-camera rotations.

    Returns:
        (...,) degrees.
    """
    R = np.asarray(R, np.float64)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R: expected (..., 3, 3), got {R.shape}")
    v = -R[..., 2, :]
    return np.rad2deg(np.arctan2(v[..., 0], -v[..., 1])) % 360.0


def box_matlab_to_edges(bbox) -> np.ndarray:
    """A PASCAL VOC / Pascal3D+ box ``[x1, y1, x2, y2]`` (MATLAB pixel indices from 1, inclusive)
    as ``(x0, y0, x1, y1)`` at pixel edges with OpenCV centres (:mod:`vpdr.data.crops`)."""
    b = np.asarray(bbox, np.float64).reshape(-1)
    if b.shape != (4,):
        raise ValueError(f"bbox: expected 4 numbers [x1, y1, x2, y2], got {b.shape}")
    return np.array([b[0] - 1.5, b[1] - 1.5, b[2] - 0.5, b[3] - 0.5])


def box_edges_to_matlab(box) -> np.ndarray:
    """Inverse of :func:`box_matlab_to_edges`."""
    b = np.asarray(box, np.float64).reshape(-1)
    if b.shape != (4,):
        raise ValueError(f"box: expected 4 numbers (x0, y0, x1, y1), got {b.shape}")
    return np.array([b[0] + 1.5, b[1] + 1.5, b[2] + 0.5, b[3] + 0.5])


def _ndc_scale(image_hw, intrinsics_format: str) -> np.ndarray:
    H, W = (float(x) for x in image_hw)
    if intrinsics_format == "ndc_isotropic":
        return np.full(2, min(H, W) / 2.0)
    if intrinsics_format == "ndc_norm_image_bounds":
        return np.array([W / 2.0, H / 2.0])
    raise ValueError(f"intrinsics_format: expected one of {NDC_FORMATS}, got {intrinsics_format!r}")


def pytorch3d_ndc_to_opencv(R, T, focal_length, principal_point, image_hw,
                            intrinsics_format: str = "ndc_isotropic"):
    """A PyTorch3D / CO3D camera (row vectors, NDC intrinsics) as (K, R, T).

    Args:
        R: (3, 3) with ``X_cam = X_world @ R + T``; T: (3,); focal_length, principal_point: (2,)
            NDC; image_hw: (H, W) pixels of the image the camera describes;
            intrinsics_format: one of :data:`NDC_FORMATS`.

    Returns:
        K (3, 3) OpenCV pixel centres, R (3, 3), T (3,) world-to-camera, OpenCV axes.
    """
    R, T = np.asarray(R, np.float64), np.asarray(T, np.float64)
    f, p = np.asarray(focal_length, np.float64).reshape(-1), np.asarray(principal_point, np.float64).reshape(-1)
    if R.shape != (3, 3) or T.shape != (3,) or f.shape != (2,) or p.shape != (2,):
        raise ValueError(f"R, T, focal_length, principal_point: expected (3, 3), (3,), (2,), (2,), got "
                         f"{R.shape}, {T.shape}, {f.shape}, {p.shape}")
    s = _ndc_scale(image_hw, intrinsics_format)
    half_wh = np.array([float(image_hw[1]), float(image_hw[0])]) / 2.0
    c = half_wh - p * s  # screen coordinates, pixel centres at +0.5
    K = colmap_to_opencv_intrinsics(intrinsics_matrix(f[0] * s[0], f[1] * s[1], c[0], c[1]))
    return K, _FLIP_XY @ R.T, _FLIP_XY @ T


def opencv_to_pytorch3d_ndc(K, R, T, image_hw, intrinsics_format: str = "ndc_isotropic"):
    """Inverse of :func:`pytorch3d_ndc_to_opencv`.

    Returns:
        R (3, 3) (right-multiplied), T (3,), focal_length (2,), principal_point (2,) in NDC.
    """
    K, R, T = (np.asarray(x, np.float64) for x in (K, R, T))
    if K.shape != (3, 3) or R.shape != (3, 3) or T.shape != (3,):
        raise ValueError(f"K, R, T: expected (3, 3), (3, 3), (3,), got {K.shape}, {R.shape}, {T.shape}")
    if abs(K[0, 1]) > 1e-12:
        raise ValueError(f"K: PyTorch3D cameras have no skew, got {K[0, 1]}")
    s = _ndc_scale(image_hw, intrinsics_format)
    half_wh = np.array([float(image_hw[1]), float(image_hw[0])]) / 2.0
    Ks = opencv_to_colmap_intrinsics(K)
    focal = np.array([Ks[0, 0], Ks[1, 1]]) / s
    principal = (half_wh - Ks[:2, 2]) / s
    return (_FLIP_XY @ R).T, _FLIP_XY @ T, focal, principal
