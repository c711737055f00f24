"""`surround-reid bench tracker`: per-frame cost of one camera's tracking at 1, 4, 8 and 16
targets at 1280x720, by stage (decode, crop, backbone, heads, post-process), batched against a
loop of single-target calls measured in the same process, for the light and the ResNet-50
configurations; beside the time, the peak memory each way of tracking adds (a batch holds every
target's activations at once) and what each network keeps resident."""

from __future__ import annotations

import time

import cv2
import numpy as np
import torch

from surround_reid_ros.core.tracking.model import ModelConfig, SiamRPNPP
from surround_reid_ros.core.tracking.siamrpn_tracker import SiamRPNTracker
from surround_reid_ros.pipeline.images import decode_image
from surround_reid_ros.ros.memory import PeakMemory, mib, resident_bytes

STAGES = ("decode", "crop", "backbone", "heads", "post")


def _frame() -> bytes:
    """A 1280x720 JPEG with texture (the cost of decoding depends on content)."""
    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur(rng.integers(0, 255, (720, 1280, 3), dtype=np.uint8), (0, 0), 3)
    return cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])[1].tobytes()


def _time_frame(tracker: SiamRPNTracker, jpeg: bytes, states, batched: bool) -> dict[str, float]:
    t: dict[str, float] = dict.fromkeys(STAGES, 0.0)
    cuda = tracker.device.type == "cuda"

    def clock() -> float:  # GPU work is asynchronous: wait for it before reading the time
        if cuda:
            torch.cuda.synchronize()
        return time.perf_counter()

    t0 = clock()
    image = decode_image(jpeg)
    t["decode"] = clock() - t0
    groups = [states] if batched else [[s] for s in states]
    model = tracker.model
    for group in groups:
        t0 = clock()
        x, scale_z = tracker.search_crops(image, group)
        t1 = clock()
        with torch.inference_mode():
            feats = model.neck(model.backbone(x))
            t2 = clock()
            kernels = [torch.cat([s.kernels[level] for s in group]) for level in range(len(group[0].kernels))]
            cls, loc = model.rpn(kernels, feats)
            t3 = clock()
        with torch.inference_mode():
            score, delta = tracker.decode(cls, loc)
        tracker.select(image.shape, group, score, delta, scale_z)
        t4 = clock()
        t["crop"] += t1 - t0
        t["backbone"] += t2 - t1
        t["heads"] += t3 - t2
        t["post"] += t4 - t3
    return t


def bench_tracker(configs: tuple[str, ...] = ("light", "resnet50"), targets: tuple[int, ...] = (1, 4, 8, 16),
                  frames: int = 5, device: str = "cpu", threads: int = 2) -> str:
    torch.set_num_threads(threads)
    jpeg = _frame()
    image = decode_image(jpeg)
    rng = np.random.default_rng(1)
    where = "GPU memory allocated by torch" if device.startswith("cuda") else "resident memory of the process"
    lines = [f"tracking cost per frame of one camera, 1280x720, device {device}, {threads} thread(s), "
             f"mean of {frames} frames (ms); peak MiB: what a frame adds to the {where}"]
    header = f"{'config':<9} {'targets':>7} {'mode':<8} " + " ".join(f"{s:>8}" for s in STAGES) + \
        f" {'total':>8} {'fps':>6} {'peak MiB':>8} {'batched/loop':>12} {'memory b/l':>10}"
    lines.append(header)
    resident = []
    for name in configs:
        before = resident_bytes(device)
        tracker = SiamRPNTracker(SiamRPNPP(ModelConfig() if name == "light" else ModelConfig.resnet50())
                                 .to(device).eval(), device=device)
        after = resident_bytes(device)
        resident.append(f"{name} {mib(None if before is None or after is None else after - before)} MiB")
        reps = frames if name == "light" else max(1, frames // 3)
        for n in targets:
            xy = rng.uniform([100, 100], [1100, 560], (n, 2))
            wh = rng.uniform(40, 160, (n, 2))
            boxes = np.concatenate([xy, xy + wh], axis=1)
            totals, peaks = {}, {}
            for batched in (False, True):
                states = tracker.init(image, boxes)
                _time_frame(tracker, jpeg, states, batched)  # warm-up
                with PeakMemory(device) as memory:
                    runs = [_time_frame(tracker, jpeg, states, batched) for _ in range(reps)]
                mean = {s: 1e3 * float(np.mean([r[s] for r in runs])) for s in STAGES}
                total = sum(mean.values())
                totals[batched], peaks[batched] = total, memory.increase
                ratio = f"{totals[True] / totals[False]:.2f}" if batched else ""
                memory_ratio = ""
                if batched:
                    memory_ratio = "n/a" if not (peaks[True] and peaks[False]) else f"{peaks[True] / peaks[False]:.2f}"
                lines.append(f"{name:<9} {n:>7} {'batched' if batched else 'loop':<8} "
                             + " ".join(f"{mean[s]:8.1f}" for s in STAGES) + f" {total:8.1f} {1e3 / total:6.1f}"
                             f" {mib(memory.increase, 1):>8} {ratio:>12} {memory_ratio:>10}")
        del tracker
    lines.append(f"network resident after loading ({where}): " + ", ".join(resident))
    return "\n".join(lines)
