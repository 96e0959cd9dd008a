"""Training options (config.yaml ``train:``); the model's are ``model:`` (vpdr.models.ModelConfig).

``TrainConfig()`` is the toy schedule (CI: a few minutes per stage on 2 CPU cores, with
``model: {depth_channels: [16, 8]}``); ``TrainConfig.paper()`` the paper's (sec. 5 "learning details").

Toy choices, measured on the oracle stores (3 training sequences per category, 240x320 frames, 60x80
network, batch 8, one thread; median e_R^rel over the pairs of each training sequence, eval mode):

- SGD lr 0.01 (the paper's), last 20% of the steps at lr 0.001 (``decay_last``): chairs 4.6-5.7 deg
  after 600 steps (171 CPU s); cars 6.1-8.4 deg with ``w_T: 0.1``, but no learning at all with
  ``w_T: 1`` (82-92 deg at step 300: the Gaussian L_T of l2-normalized SfM translations reached 381
  when sigma_T shrank, and the clipped gradient was all translation). Adam lr 1e-3 with ``w_T: 0.1``:
  cars 7.9-11.2 deg; on one sequence it learns the rotation faster than SGD but the depth slower
  (abs-rel 0.6 vs 0.12 after 400 steps: the per-sequence scale lambda drifts and Adam's steps do not
  grow with the residual).
- Stage 2: Adam lr 1e-3 (``optimizer_stage2``, ``lr_stage2``) fits better than SGD lr 0.01 in the
  same 150 steps (l_pcl 0.19 -> 0.127 vs 0.22 -> 0.167 network units).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

OPTIMIZERS = ("sgd", "adam")
PCL_LOSSES = ("nn", "chamfer")


@dataclass
class TrainConfig:
    """Options of both training stages and of the ablation switches."""

    # --- schedule ---
    steps: int = 600  # stage-1 optimizer steps
    steps_stage2: int = 150  # stage-2 (Phi_pcl) optimizer steps
    batch_size: int = 8  # Siamese pairs per step (2 x batch_size images)
    max_frame_gap: int = 0  # t' within this many stored frames of t (0: anywhere in the sequence)
    optimizer: str = "sgd"  # "sgd" (the paper: SGD with momentum) or "adam"
    lr: float = 0.01  # initial learning rate (the paper: 1e-2)
    momentum: float = 0.9  # SGD momentum (the paper's "momentum of 0.0005" reads as weight decay)
    weight_decay: float = 0.0005  # L2 weight decay
    plateau_window: int = 100  # steps per averaged training loss for the plateau test
    plateau_patience: int = 3  # windows without improvement before the learning rate drops tenfold
    min_lr: float = 1.0e-5  # the learning rate never drops below this
    decay_last: float = 0.2  # the learning rate also drops tenfold for this final fraction of the
    #   steps (0 = plateau rule only, as the paper); a short fixed budget never sees a plateau
    trunk_lr_scale: float = 1.0  # the trunk's learning rate = this times ``lr`` (0 = frozen trunk): a
    #   pretrained trunk fine-tuned at the heads' rate can fit the training scenes instead (learning bench)
    freeze_trunk_bn: bool = False  # keep the trunk's batch-norm statistics (a pretrained trunk's ImageNet ones)
    restarts: int = 1  # stage 1 starts this many runs (the first with the run's seed, the others with
    #   seeds derived from it) and goes on with the one whose training pairs fit best after
    #   ``restart_steps`` (median batch e_R^rel of their last quarter): whether stage 1 leaves its
    #   plateau depends on the seed (README "Restarts"); costs (restarts - 1) * restart_steps steps
    restart_steps: int = 0  # steps of each restart before the choice (needed when restarts > 1)
    first_sequences: int = 0  # stage 1 trains on the first this many training sequences only until step
    #   ``first_sequences_steps``, then on all (0 = all from the start): a frame that emerged across a
    #   few videos is kept as the others come in (README "A curriculum of videos"); with restarts, set
    #   first_sequences_steps >= restart_steps so that the choice is made on the first videos
    first_sequences_steps: int = 0  # the step from which every training sequence is drawn
    far_pairs: float = 0.0  # share of stage 1's pairs drawn at least ``far_pair_deg`` apart (the
    #   sequence's own relative rotation), the rest anywhere: views half a turn apart are what tells
    #   the front of a car from its back (README "Why stage 1's plateau"; 0 = off)
    far_pair_deg: float = 120.0
    grad_clip: float = 10.0  # clip the gradient norm (robustness to gross SfM errors; 0 = off)
    # --- loss weights (the paper: "set empirically to achieve convergence") ---
    w_R: float = 1.0  # rotation loss L_R (or l_R)
    w_T: float = 0.1  # translation loss L_T (or l_T); 1 stalled toy SfM (car) training (vpdr.train.config)
    w_depth: float = 1.0  # depth NLL L_D
    w_pcl: float = 1.0  # support-point fit l_pcl (stage 2)
    w_delta: float = 100.0  # occupancy mass l_delta (stage 2; its values are ~1/M, hence the weight)
    scale_momentum: float = 0.99  # moving average of the per-sequence SfM scale lambda
    # --- ablation switches ---
    prob: bool = True  # probabilistic L_R, L_T; false = NoProb (l_R, l_T)
    pcl_loss: str = "nn"  # "nn" (the paper's l_pcl + l_delta) or "chamfer" (the Chamfer ablation)
    augment_warmup: int = 200  # steps before augmentation (augment: section) starts: the network's
    #   depth must be usable before views are warped with it
    colour_jitter: float = 0.1  # brightness/contrast jitter amplitude (0 = off)
    # --- training views (vpdr.data.DataConfig; the baselines train on the same views) ---
    object_crop: bool = False  # cut every frame to its object: the box of the sequence's fused cloud
    #   projected with the frame's camera, enlarged like the single-image test crops, jittered, resized
    #   to the network input with K updated (needs the clouds; off until the learning bench measures it)
    crop_margin: float = 1.1  # object box enlarged by this factor (synth.test_crop_margin of the test crops)
    crop_scale_jitter: float = 0.1  # crop side times a log-uniform factor in [1 / (1 + j), 1 + j]
    crop_centre_jitter: float = 0.05  # crop centre moved by up to this times the crop's width / height
    background_other: float = 0.0  # probability of replacing a frame's background (off the object mask
    #   of the reconstruction) by another sequence's frame, that frame's own object painted out
    background_texture: float = 0.0  # probability of a random texture as the background
    background_flat: float = 0.0  # probability of a flat random colour as the background
    mask_threshold: float = 0.03  # object mask: depth within this fraction of the cloud's size from it
    dolly_probability: float = 0.0  # probability that an object crop is re-rendered from its depth as a
    #   camera farther away along the ray to the object's centre sees it, focal scaled to keep the
    #   object's size (photos are often taken from farther than walk-around videos; needs object_crop)
    dolly_range: tuple[float, float] = (1.0, 2.0)  # that distance factor, log-uniform in [lo, hi]
    # --- stage 2 ---
    gt_points: int = 2048  # GT cloud points per training sample in l_pcl
    optimizer_stage2: str | None = "adam"  # stage-2 optimizer (None = ``optimizer``)
    lr_stage2: float | None = 0.001  # stage-2 initial learning rate (None = ``lr``)
    # --- bookkeeping ---
    checkpoint_every: int = 200  # steps between checkpoints (a killed run resumes from the last)
    log_every: int = 10  # steps between rows of the loss CSV
    num_workers: int = 0  # DataLoader worker processes (prefetching batches)
    cache_mb: float = 256.0  # resized training frames kept in memory (per worker); 0 = none
    monitor_frames: int = 64  # after stage 1, median e_R^rel over pairs of up to this many frames
    #   of each training sequence is logged and saved in the checkpoint (0 = off)

    def __post_init__(self):
        self.dolly_range = tuple(self.dolly_range)
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"train.optimizer: expected one of {OPTIMIZERS}, got {self.optimizer!r}")
        if self.optimizer_stage2 is not None and self.optimizer_stage2 not in OPTIMIZERS:
            raise ValueError(f"train.optimizer_stage2: expected one of {OPTIMIZERS} or null, "
                             f"got {self.optimizer_stage2!r}")
        if self.lr_stage2 is not None and self.lr_stage2 <= 0:
            raise ValueError(f"train.lr_stage2: must be > 0, got {self.lr_stage2}")
        if self.pcl_loss not in PCL_LOSSES:
            raise ValueError(f"train.pcl_loss: expected one of {PCL_LOSSES}, got {self.pcl_loss!r}")
        for name in ("steps", "steps_stage2", "batch_size", "plateau_window", "checkpoint_every",
                     "log_every"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"train.{name}: must be >= 1, got {getattr(self, name)!r}")
        if self.first_sequences < 0 or not 0 <= self.first_sequences_steps <= self.steps \
                or (self.first_sequences > 0) != (self.first_sequences_steps > 0):
            raise ValueError(f"train.first_sequences (>= 0) and first_sequences_steps (in [0, train.steps = "
                             f"{self.steps}]; both 0 or both > 0): got {self.first_sequences!r}, "
                             f"{self.first_sequences_steps!r}")
        if int(self.restarts) < 1:
            raise ValueError(f"train.restarts: must be >= 1, got {self.restarts!r}")
        if self.restarts > 1 and not 1 <= self.restart_steps < self.steps:
            raise ValueError(f"train.restart_steps: with train.restarts > 1 it must be in [1, train.steps = "
                             f"{self.steps}), got {self.restart_steps!r}")
        if not 0.0 <= self.decay_last < 1.0:
            raise ValueError(f"train.decay_last: expected [0, 1), got {self.decay_last}")
        if self.trunk_lr_scale < 0:
            raise ValueError(f"train.trunk_lr_scale: must be >= 0, got {self.trunk_lr_scale}")
        if self.lr <= 0:
            raise ValueError(f"train.lr: must be > 0, got {self.lr}")

    @classmethod
    def paper(cls, **overrides) -> TrainConfig:
        """The paper's schedule: SGD (both stages), lr 1e-2 lowered tenfold on plateaus only, weight
        decay 5e-4, unit loss weights.

        Step counts, batch size and loss weights are not stated in the paper (VPNet's batch is 128;
        "the weights of the losses were empirically set to achieve convergence"); these are ours
        for one GPU.
        """
        kw = dict(steps=60_000, steps_stage2=20_000, batch_size=16, optimizer="sgd", lr=0.01, momentum=0.9,
                  weight_decay=0.0005, plateau_window=1000, plateau_patience=3, decay_last=0.0, w_T=1.0,
                  augment_warmup=5000, gt_points=10_000, optimizer_stage2=None, lr_stage2=None,
                  checkpoint_every=2000, log_every=50, num_workers=4)
        kw.update(overrides)
        return cls(**kw)

    def replace(self, **changes) -> TrainConfig:
        return dataclasses.replace(self, **changes)

    def for_stage2(self) -> TrainConfig:
        """This config with stage 2's optimizer and learning rate in ``optimizer`` and ``lr``."""
        return self.replace(optimizer=self.optimizer_stage2 or self.optimizer, lr=self.lr_stage2 or self.lr)
