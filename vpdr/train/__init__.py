"""Two-stage VpDR-Net training (paper sec. 5 "learning details").

- :func:`train_stage1`: Phi_vp and Phi_depth jointly on Siamese pairs of the stores;
- :func:`train_stage2`: Phi_pcl, its last bias initialized to an average category cloud;
- :func:`load_model`: a trained network and what prediction needs (its scale tracker).
"""

from vpdr.train.checkpoint import load_checkpoint, load_model, save_checkpoint
from vpdr.train.config import TrainConfig
from vpdr.train.stage1 import train_stage1
from vpdr.train.stage2 import train_stage2

__all__ = ["TrainConfig", "load_checkpoint", "load_model", "save_checkpoint", "train_stage1", "train_stage2"]
