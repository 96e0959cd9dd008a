"""Options of the geometry-aware data augmentation (``AugmentConfig``; config.yaml's ``augment:`` keys).

Angles in degrees; translations as fractions of ``depth_centre``, the z-depth of the scene centre
(the object) in the sample's camera, so that the same config fits metric (KinectFusion) and
up-to-scale (SfM) sequences.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

SPLATS = ("bilinear", "nearest")
COLOURS = ("backward", "splat")
DEPTH_SOURCES = ("network", "sensor")


@dataclass
class AugmentConfig:
    """Random viewpoint perturbation and depth-image-based rendering (paper sec. 4).

    Defaults: half of the samples replaced by a view a few degrees away that moved ~10% of the
    object distance towards the object.
    """

    # --- when ---------------------------------------------------------------------------------
    enabled: bool = True  # False = the NoAug ablation: augment_batch returns the batch unchanged
    probability: float = 0.5  # probability that a sample is replaced by its augmented view
    # depth to warp with: "network" (the Phi_depth prediction, the paper's choice) or "sensor"
    # (RGBD / SfM depth); read by the trainer, which passes that depth to augment_batch
    depth_source: Literal["network", "sensor"] = "network"

    # --- the perturbation (camera motion, drawn per sample) -------------------------------------
    rotation_deg: float = 3.0  # max rotation about the camera centre (uniform axis, angle U[0, max])
    orbit_deg: float = 10.0  # max rotation about the scene centre (camera orbits the object;
    #   uniform axis, angle U[0, max])
    translation: float = 0.05  # camera translation, per axis U[-t, t], fraction of depth_centre
    forward_bias: float = 0.1  # mean camera motion along its optical axis towards the object,
    #   fraction of depth_centre (moving forward mostly magnifies, so few pixels are disoccluded)
    centre_window: float = 0.5  # depth_centre = median valid depth in this central fraction of
    #   the image (height and width); the whole image if that window has no valid depth

    # --- the warp (forward splatting with a z-buffer) -------------------------------------------

    # footprint of a warped pixel: "bilinear" (2x2 neighbours, bilinear weights; no cracks up to
    # 2x magnification) or "nearest" (1 pixel)
    splat: Literal["bilinear", "nearest"] = "bilinear"
    # colour of a warped pixel: "backward" (sample the source image bilinearly where the warped
    # depth says the pixel came from, using only source pixels of agreeing depth; sharper) or
    # "splat" (blend the colours of the z-buffer's winning samples)
    colour: Literal["backward", "splat"] = "backward"
    colour_tolerance: float = 0.05  # "backward": source pixels within this relative depth of the
    #   warped point are the same surface
    blend_tolerance: float = 0.01  # relative depth band of the z-buffer: samples with
    #   z <= (1 + tol) z_min at a target pixel are blended by splat weight; 0 = winner takes all
    #   (nearest depth, ties broken by the smallest source pixel index)
    min_weight: float = 0.05  # splat weights below this are dropped (a sample ~1 pixel away neither
    #   occludes nor colours the pixel)
    fill_cracks: bool = True  # fill 1-pixel cracks inside surfaces: a hole pixel whose 3x3
    #   neighbourhood has >= crack_min_neighbours non-hole pixels that all agree in depth
    crack_min_neighbours: int = 6  # non-hole neighbours (of 8) needed to fill a crack (6: a pixel of a
    #   straight 1-pixel crack line, whose 2 neighbours along the line are holes too)
    crack_tolerance: float = 0.02  # neighbours agree if (z_max - z_min) <= tol * z_min
    hole_value: float = 0.0  # value written into every channel of hole pixels (they stay marked)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first field whose value is out of range."""
        if not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"augment.probability: expected [0, 1], got {self.probability}")
        if self.depth_source not in DEPTH_SOURCES:
            raise ValueError(f"augment.depth_source: expected one of {DEPTH_SOURCES}, "
                             f"got {self.depth_source!r}")
        for name in ("rotation_deg", "orbit_deg"):
            if not 0.0 <= getattr(self, name) <= 90.0:
                raise ValueError(f"augment.{name}: expected [0, 90], got {getattr(self, name)}")
        if self.translation < 0.0:
            raise ValueError(f"augment.translation: must be >= 0, got {self.translation}")
        # the camera must stay well in front of the scene centre
        if abs(self.forward_bias) + self.translation >= 0.9:
            raise ValueError("augment.forward_bias, augment.translation: |forward_bias| + translation must "
                             f"be < 0.9 (the camera would reach the object), got {self.forward_bias}, "
                             f"{self.translation}")
        if not 0.0 < self.centre_window <= 1.0:
            raise ValueError(f"augment.centre_window: expected (0, 1], got {self.centre_window}")
        if self.splat not in SPLATS:
            raise ValueError(f"augment.splat: expected one of {SPLATS}, got {self.splat!r}")
        if self.colour not in COLOURS:
            raise ValueError(f"augment.colour: expected one of {COLOURS}, got {self.colour!r}")
        if self.colour_tolerance < 0.0:
            raise ValueError(f"augment.colour_tolerance: must be >= 0, got {self.colour_tolerance}")
        if self.blend_tolerance < 0.0:
            raise ValueError(f"augment.blend_tolerance: must be >= 0, got {self.blend_tolerance}")
        if not 0.0 <= self.min_weight < 1.0:
            raise ValueError(f"augment.min_weight: expected [0, 1), got {self.min_weight}")
        if not 1 <= self.crack_min_neighbours <= 8:
            raise ValueError(f"augment.crack_min_neighbours: expected 1..8, got {self.crack_min_neighbours}")
        if self.crack_tolerance < 0.0:
            raise ValueError(f"augment.crack_tolerance: must be >= 0, got {self.crack_tolerance}")
