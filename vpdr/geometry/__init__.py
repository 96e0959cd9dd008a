"""Geometry helpers shared by every stage.

Conventions (used everywhere in vpdr):

- A camera pose ``g = (R, T)`` maps **world to camera**: ``p_cam = R @ p_world + T``
  (column vectors). The camera centre is ``C = -R^T T``.
- Camera axes are OpenCV's: x right, y down, z forward. Depth is the z coordinate in the
  camera frame ("z-depth"), not the distance along the ray.
- Pixel coordinates follow OpenCV: the centre of pixel (column u, row v) is at ``(u, v)``.
  COLMAP and Open3D's ``create_rays_pinhole`` / ``VoxelBlockGrid.integrate`` put pixel centres at
  ``+0.5``; convert with :func:`vpdr.geometry.camera.colmap_to_opencv_intrinsics`.
- Similarity transforms ``(s, R, t)`` map ``x -> s R x + t``.
- Units are whatever the data carries: metres for ground truth and RGBD tracking, arbitrary
  "SfM units" for COLMAP reconstructions (see the store's ``units`` attribute).

Functions accept NumPy arrays or torch tensors with arbitrary leading batch dimensions
unless their docstring says otherwise.
"""

from vpdr.geometry.align import align_poses_axes, align_poses_sim3, umeyama
from vpdr.geometry.camera import (
    colmap_to_opencv_intrinsics,
    crop_intrinsics,
    depth_to_points,
    intrinsics_matrix,
    opencv_to_colmap_intrinsics,
    project,
    scale_intrinsics,
)
from vpdr.geometry.conventions import (
    c2w_to_w2c,
    colmap_qvec_to_rotation,
    middlebury_par_to_w2c,
    opengl_c2w_to_w2c,
    rotation_to_colmap_qvec,
    w2c_to_c2w,
    w2c_to_middlebury_par,
    w2c_to_opengl_c2w,
)
from vpdr.geometry.rotation import (
    geodesic_angle,
    random_rotation,
    rotation_6d_to_matrix,
    so3_exp,
    so3_log,
)
from vpdr.geometry.transform import (
    VIEWPOINT_EULER,
    camera_centre,
    compose_poses,
    invert_pose,
    level_camera,
    look_at,
    relative_pose,
    transform_points,
    viewpoint_angles,
    viewpoint_rotation,
)

__all__ = [
    "VIEWPOINT_EULER",
    "c2w_to_w2c",
    "colmap_qvec_to_rotation",
    "middlebury_par_to_w2c",
    "opengl_c2w_to_w2c",
    "rotation_to_colmap_qvec",
    "w2c_to_c2w",
    "w2c_to_middlebury_par",
    "w2c_to_opengl_c2w",
    "align_poses_axes",
    "align_poses_sim3",
    "camera_centre",
    "colmap_to_opencv_intrinsics",
    "compose_poses",
    "crop_intrinsics",
    "depth_to_points",
    "geodesic_angle",
    "intrinsics_matrix",
    "invert_pose",
    "level_camera",
    "look_at",
    "opencv_to_colmap_intrinsics",
    "project",
    "random_rotation",
    "relative_pose",
    "rotation_6d_to_matrix",
    "scale_intrinsics",
    "so3_exp",
    "so3_log",
    "transform_points",
    "viewpoint_angles",
    "viewpoint_rotation",
    "umeyama",
]
