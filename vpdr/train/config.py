"""Training options (config.yaml ``train:``); the model's are ``model:`` (vpdr.models.ModelConfig)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class TrainConfig:
    """Options of both training stages and of the ablation switches."""

    # --- schedule ---
    steps: int = 1500  # stage-1 optimizer steps
    steps_stage2: int = 400  # stage-2 (Phi_pcl) optimizer steps
    batch_size: int = 8  # Siamese pairs per step (2 x batch_size images)
    max_frame_gap: int = 0  # t' within this many stored frames of t (0: anywhere in the sequence)
    optimizer: str = "sgd"  # "sgd" (the paper: SGD with momentum) or "adam"
    lr: float = 0.01  # initial learning rate (the paper: 1e-2)
    momentum: float = 0.9  # SGD momentum (the paper's "momentum of 0.0005" reads as weight decay)
    weight_decay: float = 0.0005  # L2 weight decay
    plateau_window: int = 100  # steps per averaged training loss for the plateau test
    plateau_patience: int = 3  # windows without improvement before the learning rate drops tenfold
    min_lr: float = 1.0e-5  # the learning rate never drops below this
    grad_clip: float = 10.0  # clip the gradient norm (robustness to gross SfM errors; 0 = off)
    # --- loss weights (the paper: "set empirically to achieve convergence") ---
    w_R: float = 1.0  # rotation loss L_R (or l_R)
    w_T: float = 1.0  # translation loss L_T (or l_T)
    w_depth: float = 1.0  # depth NLL L_D
    w_pcl: float = 1.0  # support-point fit l_pcl (stage 2)
    w_delta: float = 100.0  # occupancy mass l_delta (stage 2; its values are ~1/M, hence the weight)
    scale_momentum: float = 0.99  # moving average of the per-sequence SfM scale lambda
    # --- ablation switches ---
    prob: bool = True  # probabilistic L_R, L_T; false = NoProb (l_R, l_T)
    pcl_loss: str = "nn"  # "nn" (the paper's l_pcl + l_delta) or "chamfer" (the Chamfer ablation)
    augment_warmup: int = 300  # steps before augmentation (augment: section) starts: the network's
    #   depth must be usable before views are warped with it
    colour_jitter: float = 0.1  # brightness/contrast jitter amplitude (0 = off)
    # --- stage 2 ---
    gt_points: int = 2048  # GT cloud points per training sample in l_pcl
    # --- bookkeeping ---
    checkpoint_every: int = 200  # steps between checkpoints (a killed run resumes from the last)
    log_every: int = 10  # steps between rows of the loss CSV
    num_workers: int = 0  # DataLoader worker processes (prefetching batches)

    def __post_init__(self):
        if self.optimizer not in ("sgd", "adam"):
            raise ValueError(f"train.optimizer: expected 'sgd' or 'adam', got {self.optimizer!r}")
        if self.pcl_loss not in ("nn", "chamfer"):
            raise ValueError(f"train.pcl_loss: expected 'nn' or 'chamfer', got {self.pcl_loss!r}")
        if self.steps < 1 or self.batch_size < 1:
            raise ValueError("train.steps and train.batch_size must be >= 1")
