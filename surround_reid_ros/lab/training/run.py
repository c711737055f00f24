"""What every training run does first: its folder, torch's threads and seed, the data seed and
the device (``core.checkpoints.resolve_device``), so that a seed means the same in both trainings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from surround_reid_ros.core.checkpoints import resolve_device


def prepare_run(out: Path, threads: int, seed: int, device: str) -> tuple[np.random.Generator, torch.device]:
    """The run's data generator and device, after making ``out`` and seeding torch."""
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    return np.random.default_rng(seed), torch.device(resolve_device(device))
