"""The SiamRPN++ tracking step for many targets of one camera at once (pysot's SiamRPNTracker).

Per target: an exemplar crop of context 0.5 around the box at 127 x 127, a search crop
255/127 times larger around the last position, both padded with the image's mean colour;
the score map is re-weighted by a scale and ratio change penalty and a cosine window,
and the size is smoothed with a learning rate. All active targets go through one
batched forward pass per frame; their kernels (template features) live with them.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812

from surround_reid_ros.core.tracking.anchors import SCORE_SIZE, anchor_grid
from surround_reid_ros.core.tracking.model import SiamRPNPP, fold_batchnorm
from surround_reid_ros.core.tracking.siamrpn_params import TrackerParams

__all__ = ["SiamRPNTracker", "TrackState", "TrackerParams", "context_size", "crop_square"]


def context_size(w: np.ndarray, h: np.ndarray, amount: float) -> np.ndarray:
    """Side of the square exemplar region: sqrt((w + p)(h + p)) with p = amount * (w + h)."""
    p = amount * (w + h)
    return np.sqrt((w + p) * (h + p))


def crop_square(image: np.ndarray, centre: tuple[float, float], side: float, out: int,
                mean: np.ndarray) -> np.ndarray:
    """The square of ``side`` pixels around ``centre``, resized to out x out, mean-padded outside the image."""
    scale = out / max(side, 1e-6)
    cx, cy = centre
    # affine map from the square to the output: pixel centres align as in pysot's get_subwindow
    m = np.array([[scale, 0.0, (out - 1) / 2 - cx * scale], [0.0, scale, (out - 1) / 2 - cy * scale]])
    border = tuple(float(v) for v in mean)
    return cv2.warpAffine(image, m, (out, out), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                          borderValue=border)


def _to_tensor(crops: list[np.ndarray], device: torch.device) -> torch.Tensor:
    """(N, 3, H, W) float tensor, 0..255 BGR as pysot feeds it, in channels-last memory (the HWC
    crops already are; oneDNN's depthwise convolutions run about twice as fast on it)."""
    arr = np.stack(crops).astype(np.float32)
    return torch.from_numpy(arr).permute(0, 3, 1, 2).to(device).contiguous(memory_format=torch.channels_last)


@dataclass
class TrackState:
    """What the tracker keeps per target between frames."""

    centre: np.ndarray  # (2,)
    size: np.ndarray  # (2,) w, h
    kernels: list[torch.Tensor]  # per level, (1, hidden, 5, 5)
    score: float = 1.0


class SiamRPNTracker:
    def __init__(self, model: SiamRPNPP, params: TrackerParams | None = None, device: str = "cpu") -> None:
        # inference copy: batch norms folded into the convolutions, channels-last weights
        self.model = fold_batchnorm(copy.deepcopy(model)).eval().to(memory_format=torch.channels_last)
        self.params = params or TrackerParams()
        self.device = torch.device(device)
        self.anchors = anchor_grid().reshape(-1, 4)  # (A*25*25, 4), (cx, cy, w, h) in crop pixels
        hanning = np.hanning(SCORE_SIZE)
        self.window = np.tile(np.outer(hanning, hanning).ravel(), self.model.anchor_num)

    # -- templates ------------------------------------------------------------------------
    @torch.inference_mode()
    def init(self, image: np.ndarray, boxes: np.ndarray) -> list[TrackState]:
        """New targets from boxes (N, 4) x_min, y_min, x_max, y_max: their exemplar kernels."""
        boxes = np.asarray(boxes, float).reshape(-1, 4)
        if len(boxes) == 0:
            return []
        mean = np.array(cv2.mean(image)[:3])  # the padding colour (cv2.mean: ~20x faster than numpy)
        centres = (boxes[:, :2] + boxes[:, 2:]) / 2
        sizes = np.maximum(boxes[:, 2:] - boxes[:, :2], 1.0)
        sz = context_size(sizes[:, 0], sizes[:, 1], self.params.context_amount)
        crops = [crop_square(image, c, s, self.params.exemplar_size, mean) for c, s in zip(centres, sz, strict=True)]
        kernels = self.model.template(_to_tensor(crops, self.device))
        return [TrackState(centres[i].copy(), sizes[i].copy(), [k[i:i + 1] for k in kernels])
                for i in range(len(boxes))]

    # -- one frame for all targets -------------------------------------------------------
    def search_crops(self, image: np.ndarray, states: list[TrackState]) -> tuple[torch.Tensor, np.ndarray]:
        """The batch of 255 x 255 search crops around the targets, and each crop's scale."""
        p = self.params
        mean = np.array(cv2.mean(image)[:3])  # the padding colour (cv2.mean: ~20x faster than numpy)
        sizes = np.stack([s.size for s in states])
        s_z = context_size(sizes[:, 0], sizes[:, 1], p.context_amount)
        s_x = s_z * p.instance_size / p.exemplar_size
        crops = [crop_square(image, st.centre, sx, p.instance_size, mean) for st, sx in zip(states, s_x, strict=True)]
        return _to_tensor(crops, self.device), p.exemplar_size / s_z

    @torch.inference_mode()
    def forward(self, states: list[TrackState], x: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """Scores (N, A*25*25) and box deltas (N, 4, A*25*25) of every target in one pass."""
        kernels = [torch.cat([st.kernels[level] for st in states]) for level in range(len(states[0].kernels))]
        return self.decode(*self.model.track(kernels, x))

    def decode(self, cls: torch.Tensor, loc: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """The heads' outputs as host arrays: foreground probability (N, A*25*25), deltas (N, 4, A*25*25)."""
        n, a = cls.shape[0], self.model.anchor_num
        score = F.softmax(cls.reshape(n, 2, a, SCORE_SIZE, SCORE_SIZE), dim=1)[:, 1].reshape(n, -1).cpu().numpy()
        delta = loc.reshape(n, 4, -1).cpu().numpy()
        return score, delta

    def select(self, image_shape: tuple[int, ...], states: list[TrackState], score: np.ndarray, delta: np.ndarray,
               scale_z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pysot's post-processing per target: penalties, window, best anchor, smoothed size."""
        p = self.params
        height, width = image_shape[:2]
        anchors = self.anchors
        n = len(states)
        boxes_out, scores_out = np.zeros((n, 4)), np.zeros(n)
        for i, st in enumerate(states):
            dx = delta[i, 0] * anchors[:, 2] + anchors[:, 0] - (p.instance_size // 2)
            dy = delta[i, 1] * anchors[:, 3] + anchors[:, 1] - (p.instance_size // 2)
            w = np.exp(delta[i, 2]) * anchors[:, 2]
            h = np.exp(delta[i, 3]) * anchors[:, 3]
            target = st.size * scale_z[i]
            s_c = _change(_sz(w, h) / _sz(target[0], target[1]))  # scale penalty
            r_c = _change((target[0] / target[1]) / (w / h))  # ratio penalty
            penalty = np.exp(-(r_c * s_c - 1) * p.penalty_k)
            pscore = penalty * score[i]
            pscore = pscore * (1 - p.window_influence) + self.window * p.window_influence
            best = int(np.argmax(pscore))
            lr = penalty[best] * score[i, best] * p.lr
            cx = st.centre[0] + dx[best] / scale_z[i]
            cy = st.centre[1] + dy[best] / scale_z[i]
            new_w = st.size[0] * (1 - lr) + w[best] / scale_z[i] * lr
            new_h = st.size[1] * (1 - lr) + h[best] / scale_z[i] * lr
            cx, cy = np.clip(cx, 0, width), np.clip(cy, 0, height)
            new_w, new_h = np.clip(new_w, 10, width), np.clip(new_h, 10, height)
            st.centre = np.array([cx, cy])
            st.size = np.array([new_w, new_h])
            st.score = float(score[i, best])
            boxes_out[i] = [cx - new_w / 2, cy - new_h / 2, cx + new_w / 2, cy + new_h / 2]
            scores_out[i] = st.score
        return boxes_out, scores_out

    def correct(self, states: list[TrackState], boxes: np.ndarray) -> None:
        """Move targets to measured boxes (N, 4) without touching their templates: the next
        search crop is centred and sized on them."""
        boxes = np.asarray(boxes, float).reshape(-1, 4)
        for st, box in zip(states, boxes, strict=True):
            st.centre = (box[:2] + box[2:]) / 2
            st.size = np.maximum(box[2:] - box[:2], 1.0)

    def track(self, image: np.ndarray, states: list[TrackState]) -> tuple[np.ndarray, np.ndarray]:
        """Move every target to this frame: returns boxes (N, 4) and scores C_T (N,); updates states."""
        if not states:
            return np.zeros((0, 4)), np.zeros(0)
        x, scale_z = self.search_crops(image, states)
        score, delta = self.forward(states, x)
        return self.select(image.shape, states, score, delta, scale_z)


def _change(r: np.ndarray) -> np.ndarray:
    return np.maximum(r, 1.0 / r)


def _sz(w, h):
    pad = (w + h) * 0.5
    return np.sqrt((w + pad) * (h + pad))
