"""Appearance features of vehicle boxes for cross-camera association (what the fusion engine calls).

The crop is ``preprocess.preprocess_crop``, the very function that made the training and test
crops, so online features and the offline evaluation see the same pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from surround_reid_ros.core.reid.preprocess import preprocess_crop, to_tensor_batch
from surround_reid_ros.core.reid.weights import SHIPPED, load_reid_model


class FeatureExtractor:
    """L2-normalised attention-BDBnet features of vehicle boxes, one batched forward pass per call."""

    def __init__(self, weights: str | Path | None = None, device: str = "cpu") -> None:
        self.device = torch.device(device)
        self.weights = Path(weights) if weights else SHIPPED  # which network: caches key on it
        self.model = load_reid_model(weights, str(self.device))
        self.size = int(self.model.config.size)

    @property
    def dim(self) -> int:
        return int(self.model.config.feature_dim)

    def crop(self, image_bgr: np.ndarray, box_xyxy: Sequence[float] | np.ndarray) -> np.ndarray:
        """The network's input crop of one box (uint8 BGR, size x size), as in training."""
        return preprocess_crop(image_bgr, box_xyxy, self.size)

    def embed(self, crops: Sequence[np.ndarray]) -> np.ndarray:
        """(N, dim) float32 unit-norm features of preprocessed crops."""
        if len(crops) == 0:
            return np.zeros((0, self.dim), np.float32)
        with torch.inference_mode():
            feature = self.model(to_tensor_batch(np.stack(crops)).to(self.device))["feature"]
            return torch.nn.functional.normalize(feature.float(), dim=1).cpu().numpy().astype(np.float32)

    def extract(self, image_bgr: np.ndarray, boxes: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """(N, dim) features of the (N, 4) xyxy boxes of one image."""
        boxes = np.asarray(boxes, float).reshape(-1, 4)
        return self.embed([self.crop(image_bgr, b) for b in boxes])
