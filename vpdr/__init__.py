"""vpdr: learning 3D object categories from videos (VpDR-Net, Novotny et al., ICCV 2017).

Sub-packages, one concern each:

- :mod:`vpdr.geometry` -- rotations, rigid/similarity transforms, projection, alignment
  (the only place the pose convention is implemented);
- :mod:`vpdr.io` -- the one door to storage (sequence folders, Zarr stores);
- :mod:`vpdr.synth` -- procedural object categories with full ground truth;
- :mod:`vpdr.reconstruct` -- per-sequence (K, g, D) by COLMAP (RGB) or RGBD tracking;
- :mod:`vpdr.models`, :mod:`vpdr.losses`, :mod:`vpdr.train` -- VpDR-Net;
- :mod:`vpdr.metrics`, :mod:`vpdr.evaluate` -- the paper's metrics and tables.
"""

__version__ = "0.1.0"
