"""Two-stage VpDR-Net training (paper sec. 5 "learning details").

- :func:`train_stage1`: Phi_vp and Phi_depth jointly on Siamese pairs of the stores;
- :func:`train_stage2`: Phi_pcl, its last bias initialized to an average category cloud;
- :func:`load_model`: a trained network and its checkpoint (scale tracker, training intrinsics).
"""

from vpdr.train.checkpoint import CheckpointError, load_checkpoint, load_model, save_checkpoint
from vpdr.train.config import TrainConfig
from vpdr.train.monitor import predict_store_poses, relative_rotation_errors
from vpdr.train.stage1 import train_stage1
from vpdr.train.stage2 import average_category_cloud, read_cloud, train_stage2

__all__ = [
    "CheckpointError",
    "TrainConfig",
    "average_category_cloud",
    "load_checkpoint",
    "load_model",
    "predict_store_poses",
    "read_cloud",
    "relative_rotation_errors",
    "save_checkpoint",
    "train_stage1",
    "train_stage2",
]
