"""Per-sequence reconstruction of (K, g, D).

- :mod:`vpdr.reconstruct.sfm` -- RGB frames to cameras and sparse points with COLMAP (pycolmap),
  run in a child process so that a COLMAP abort becomes a failed sequence with a reason;
- :mod:`vpdr.reconstruct.dense` -- dense depth per RGB frame from the SfM poses (COLMAP PatchMatch
  where pycolmap has CUDA, else OpenCV SGBM on rectified neighbour pairs, fused);
- :mod:`vpdr.reconstruct.rgbd` and :mod:`vpdr.reconstruct.fuse` -- RGBD tracking and point-cloud fusion.

Frame extraction (video or image folder to working-resolution frames) is :mod:`vpdr.frames`.
"""
