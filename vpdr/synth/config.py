"""Options of the procedural generator (one dataclass; config.yaml's ``synth:`` keys are its fields)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

CAPTURES = ("walkaround", "turntable")  # values of SynthConfig.capture


@dataclass
class SynthConfig:
    """Generator settings. Lengths in metres, angles in degrees, image sizes in pixels.

    Defaults are the toy demo (240x320 frames, 30-48 frames per sequence raised to 54-72 by
    ``max_step_deg``, about 0.1 s per frame on one core).
    Ranges are ``(low, high)`` and are sampled uniformly per sequence (or per test image).
    """

    # --- video frames -------------------------------------------------------------------------
    height: int = 240  # frame height (pixels)
    width: int = 320  # frame width (pixels)
    fov_deg: float = 60.0  # horizontal field of view; fx = fy = width / 2 / tan(fov / 2), centred cx, cy
    n_frames: tuple[int, int] = (30, 48)  # frames per sequence, inclusive range
    max_step_deg: float = 5.0  # more frames than n_frames if needed so that the azimuth step stays
    #   below this (measured: hybrid RGBD odometry on chairs drifts 0.13-0.23 deg at 5 deg steps and
    #   loses track at some 7-8 deg steps; SfM on cars is fine with 0 = off)
    fps: float = 10.0  # frame rate written into video.mp4
    capture: str = "walkaround"  # "walkaround": a hand-held camera circles the static object;
    #   "turntable": a fixed camera (tripod) films the object turning about the vertical axis through
    #   its centre in a static room (n_frames and max_step_deg then count the object's turn)

    # --- hand-held walk-around path (around the object's centre) ------------------------------
    arc_deg: tuple[float, float] = (270.0, 360.0)  # azimuth covered by the path (360 = full circle)
    elevation_deg: tuple[float, float] = (10.0, 40.0)  # camera elevation above the object centre
    elevation_wobble_deg: float = 5.0  # amplitude of the slow elevation change along the path
    radius: tuple[float, float] = (0.95, 1.35)  # path radius in object sizes (bounding-box diagonals)
    radius_wobble: float = 0.08  # relative amplitude of the slow radius change along the path
    position_jitter: float = 0.02  # camera position noise, std in path radii
    target_jitter: float = 0.03  # look-at target noise, std in object sizes
    roll_jitter_deg: float = 2.0  # roll about the optical axis, std
    jitter_frames: float = 3.0  # smoothness of the jitter: Gaussian correlation length in frames (0 = iid)

    # --- turntable (capture = "turntable"; camera on a tripod at elevation_deg / radius, no jitter) ---
    turntable_arc_deg: tuple[float, float] = (360.0, 360.0)  # turn of the object over the sequence
    #   (360 = full turn), in equal steps and a random direction

    # --- scene --------------------------------------------------------------------------------
    backdrop: bool = True  # four textured walls around the scene (else sky beyond the floor)
    backdrop_distance: float = 2.3  # wall distance from the object in path radii
    n_clutter: int = 6  # static boxes / cylinders on the floor outside the camera path
    clutter_size: tuple[float, float] = (0.15, 0.45)  # clutter extent in object sizes
    ambient: float = 0.35  # ambient light fraction (the rest is one Lambertian sun)
    shadows: bool = True  # cast the sun's shadows (one extra ray per pixel)
    rgb_noise_std: float = 1.5  # Gaussian image noise, std in 8-bit grey levels
    texture_scales: tuple[float, float, float] = (3.0, 12.0, 40.0)  # colour noise frequencies (cycles
    #   per object size): large colour patches, blobs, fine speckles; the fine one feeds SIFT
    object_texture_scales: tuple[float, float, float] | None = None  # the object's own frequencies (None
    #   = texture_scales); [0.1, 0.1, 40] paints each body one colour with speckles: the large patches
    #   and blobs are marks unique to an instance, which let each video keep a frame of its own
    #   (README, the learning bench)

    shape_ranges: dict | None = None  # {parameter: [low, high]} in place of the category's shape ranges
    #   (vpdr.synth.shapes.CAR_PARAMS / CHAIR_PARAMS; e.g. {cabin_offset: [-0.15, -0.08]} for cars
    #   whose cabin always sits rearwards); the other parameters keep their draws

    # --- depth sensor (written to depth/*.png; the GT folder keeps the clean depth) -----------
    depth_noise: tuple[float, float, float] = (0.0012, 0.0019, 0.4)  # (a, b, z0): std = a + b (z - z0)^2
    #   metres, Kinect-v1 axial noise (Nguyen et al., 3DIMPVT 2012)
    depth_disparity_bf: float = 43.5  # baseline x focal (m px) of the disparity quantizer; 0 = off
    depth_disparity_step: float = 0.125  # disparity quantization step (px)
    depth_range: tuple[float, float] = (0.4, 8.0)  # sensor min / max range (metres); outside -> hole
    depth_dropout: float = 0.005  # fraction of random missing pixels (seeds of small holes)
    depth_edge_threshold: float = 0.05  # relative depth jump in a 3x3 window that drops a pixel
    depth_grazing_deg: float = 80.0  # incidence angle beyond which the sensor returns nothing

    # --- ground truth -------------------------------------------------------------------------
    gt_points: int = 30000  # points sampled on the instance's outer surface (points.ply)

    # --- single-image test set (Pascal3D stand-in) ---------------------------------------------
    test_height: int = 96  # crop height after resizing; the crop aspect is test_height / test_width
    test_width: int = 128  # crop width after resizing
    test_focal: float = 240.0  # focal of the network's standard intrinsics K_std at the crop size (px)
    test_render_height: int = 240  # full image rendered before cropping
    test_render_width: int = 320
    test_fov_deg: tuple[float, float] = (35.0, 70.0)  # horizontal field of view of the full image
    test_elevation_deg: tuple[float, float] = (5.0, 45.0)
    test_scale_jitter: tuple[float, float] = (0.85, 1.18)  # crop focal / test_focal, log-uniform: the
    #   camera distance is set per view so that the crop's focal is near K_std's (small PnP residual)
    test_crop_margin: float = 1.1  # the mask box is enlarged by this factor before fixing the aspect
    test_instances: int = 8  # unseen instances per category; images draw instances round-robin

    def __post_init__(self) -> None:
        self.validate()

    @property
    def test_aspect(self) -> float:
        """Crop aspect ratio H / W (0.75 = 3:4 by default)."""
        return self.test_height / self.test_width

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first field whose value is out of range."""
        if self.capture not in CAPTURES:
            raise ValueError(f"synth.capture: expected one of {CAPTURES}, got {self.capture!r}")
        if self.shape_ranges is not None and not isinstance(self.shape_ranges, dict):
            raise ValueError(f"synth.shape_ranges: expected a mapping {{parameter: [low, high]}} or null, "
                             f"got {self.shape_ranges!r}")
        for name in (
            "height",
            "width",
            "test_height",
            "test_width",
            "test_render_height",
            "test_render_width",
            "gt_points",
            "test_instances",
        ):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"synth.{name}: must be a positive integer, got {getattr(self, name)!r}")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (tuple, list)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v):
                if v[0] > v[1]:
                    raise ValueError(f"synth.{f.name}: range (low, high) must have low <= high, got {v}")
        if self.n_frames[0] < 2:
            raise ValueError(f"synth.n_frames: need at least 2 frames, got {self.n_frames}")
        if not 0.0 < self.fov_deg < 170.0:
            raise ValueError(f"synth.fov_deg: expected (0, 170), got {self.fov_deg}")
        if not 0.0 < self.arc_deg[1] <= 360.0:
            raise ValueError(f"synth.arc_deg: expected within (0, 360], got {self.arc_deg}")
        if not 0.0 < self.turntable_arc_deg[0] <= self.turntable_arc_deg[1] <= 360.0:
            raise ValueError(f"synth.turntable_arc_deg: expected within (0, 360], got {self.turntable_arc_deg}")
        wobble = self.elevation_wobble_deg if self.capture == "walkaround" else 0.0  # a tripod does not wobble
        if self.elevation_deg[0] - wobble <= 0.0 or self.elevation_deg[1] >= 85.0:
            raise ValueError(
                "synth.elevation_deg: the camera must stay above the object centre's "
                f"horizon and below 85 deg, got {self.elevation_deg} +- {wobble}"
            )
        for name in (
            "max_step_deg",
            "jitter_frames",
            "position_jitter",
            "target_jitter",
            "roll_jitter_deg",
            "depth_dropout",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"synth.{name}: must be >= 0, got {getattr(self, name)}")
        if self.n_clutter < 0:
            raise ValueError(f"synth.n_clutter: must be >= 0, got {self.n_clutter}")
        if not 0.0 <= self.ambient <= 1.0:
            raise ValueError(f"synth.ambient: expected [0, 1], got {self.ambient}")
        if len(self.texture_scales) != 3:
            raise ValueError(f"synth.texture_scales: expected 3 frequencies, got {self.texture_scales}")
        if self.object_texture_scales is not None and len(self.object_texture_scales) != 3:
            raise ValueError(f"synth.object_texture_scales: expected 3 frequencies or null, "
                             f"got {self.object_texture_scales}")
        if len(self.depth_noise) != 3:
            raise ValueError(f"synth.depth_noise: expected (a, b, z0), got {self.depth_noise}")
        if self.test_crop_margin < 1.0:
            raise ValueError(f"synth.test_crop_margin: must be >= 1, got {self.test_crop_margin}")
