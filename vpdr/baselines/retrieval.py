"""Aubry et al.-style exemplar retrieval (the paper's point-cloud baseline).

Each training frame is an exemplar with its sequence's ground-truth cloud and its pose. A test
image retrieves the exemplar nearest in a whitened HOG descriptor (exemplar-LDA style: the
descriptor is whitened by the covariance of all exemplars, then compared by cosine), and the
exemplar's cloud is placed in the test camera through the exemplar's pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from skimage.feature import hog
from sklearn.decomposition import PCA
from sklearn.neighbors import NearestNeighbors


@dataclass
class RetrievalConfig:
    hog_size: tuple[int, int] = (64, 80)  # (height, width) the image is resized to for HOG
    cell: int = 8  # HOG cell size in pixels
    n_components: int = 256  # whitened dimensions kept (capped by the number of exemplars)


def hog_descriptor(image: np.ndarray, cfg: RetrievalConfig) -> np.ndarray:
    """HOG of an (H, W, 3) uint8 RGB image resized to ``cfg.hog_size``: (D,) float32."""
    h, w = cfg.hog_size
    g = cv2.cvtColor(cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA), cv2.COLOR_RGB2GRAY)
    # OpenCV 5 dropped HOGDescriptor; scikit-image's is the Dalal-Triggs one.
    return hog(g, orientations=9, pixels_per_cell=(cfg.cell, cfg.cell), cells_per_block=(2, 2),
               feature_vector=True).astype(np.float32)


class ExemplarIndex:
    """Whitened-HOG nearest-neighbour index over exemplar images."""

    def __init__(self, images: list[np.ndarray], cfg: RetrievalConfig | None = None):
        if len(images) < 2:
            raise ValueError(f"ExemplarIndex: need at least 2 exemplars, got {len(images)}")
        self.cfg = cfg or RetrievalConfig()
        X = np.stack([hog_descriptor(im, self.cfg) for im in images])
        k = min(self.cfg.n_components, len(X) - 1, X.shape[1])
        self.pca = PCA(n_components=k, whiten=True, random_state=0).fit(X)
        self.nn = NearestNeighbors(n_neighbors=1, metric="cosine").fit(self.pca.transform(X))

    def query(self, images: list[np.ndarray]) -> np.ndarray:
        """Index (Q,) of the nearest exemplar of each query image."""
        X = np.stack([hog_descriptor(im, self.cfg) for im in images])
        return self.nn.kneighbors(self.pca.transform(X), return_distance=False)[:, 0]
