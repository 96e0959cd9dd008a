"""VpDR-Net (ICCV 2017, supplementary A.2): trunk + hypercolumn, Phi_vp, Phi_depth, Phi_pcl.

``VpDRNet(ModelConfig())`` is the toy network, ``VpDRNet(ModelConfig.paper())`` the paper's.
"""

from vpdr.models.backbone import Bottleneck, Hypercolumn, ResNetTrunk, build_trunk
from vpdr.models.config import TRUNKS, ModelConfig
from vpdr.models.efficientnet import EfficientNetLite0, EfficientNetLite0Trunk
from vpdr.models.heads import DepthHead, UpProjection, ViewpointHead, VpDownBlock, zero_insert_conv5x5
from vpdr.models.pointnet import PointCloudHead, ResidualFC, sample_at_pixels
from vpdr.models.vpdr_net import VpDRNet, count_parameters

__all__ = [
    "Bottleneck",
    "DepthHead",
    "EfficientNetLite0",
    "EfficientNetLite0Trunk",
    "Hypercolumn",
    "ModelConfig",
    "PointCloudHead",
    "ResNetTrunk",
    "ResidualFC",
    "TRUNKS",
    "UpProjection",
    "ViewpointHead",
    "VpDRNet",
    "VpDownBlock",
    "build_trunk",
    "count_parameters",
    "sample_at_pixels",
    "zero_insert_conv5x5",
]
