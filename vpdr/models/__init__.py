"""VpDR-Net (ICCV 2017, supplementary A.2): trunk + hypercolumn, Phi_vp, Phi_depth, Phi_pcl.

``VpDRNet(ModelConfig())`` is the toy network, ``VpDRNet(ModelConfig.paper())`` the paper's.
"""

from vpdr.models.backbone import Bottleneck, Hypercolumn, ResNetTrunk
from vpdr.models.config import ModelConfig
from vpdr.models.heads import DepthHead, UpProjection, ViewpointHead, VpDownBlock, zero_insert_conv5x5
from vpdr.models.pointnet import PointCloudHead, ResidualFC, sample_at_pixels
from vpdr.models.vpdr_net import VpDRNet, count_parameters

__all__ = [
    "Bottleneck",
    "DepthHead",
    "Hypercolumn",
    "ModelConfig",
    "PointCloudHead",
    "ResNetTrunk",
    "ResidualFC",
    "UpProjection",
    "ViewpointHead",
    "VpDRNet",
    "VpDownBlock",
    "count_parameters",
    "sample_at_pixels",
    "zero_insert_conv5x5",
]
