"""Baselines the paper compares with (section 5, supplementary B.1).

- :mod:`vpdr.baselines.vpnet`: VPNet, 24-bin Euler-angle softmaxes + regressed T;
- :mod:`vpdr.baselines.berhu`: BerHu-Net's loss and MC-dropout confidence;
- :mod:`vpdr.baselines.retrieval`: Aubry et al.-style exemplar retrieval of point clouds.
"""
