"""`surround-reid bench simulate`: how fast the simulator writes a sequence, where the time goes,
and that cost as a ratio to a baseline measured in the same process (JPEG-encoding the same
1280x720 images), so the figure can be compared across machines."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import cv2

from surround_reid_ros.lab.simulation.sequence import STAGES, simulate_sequence
from surround_reid_ros.pipeline.images import decode_image
from surround_reid_ros.ros.bags import typestore as ts
from surround_reid_ros.ros.bags.bag import iter_raw, open_reader


def bench_simulate(scenario: str = "stop_and_go", seconds: float = 3.0, size: tuple[int, int] = (1280, 720),
                   threads: int = 3) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bench"
        info = simulate_sequence(bag, scenario, 0, seconds, 30.0, size, progress=False, threads=threads)
        # baseline: decode the bag's images and JPEG-encode them again, in this process
        reader = open_reader(bag)
        images = [decode_image(ts.deserialize(r.data, r.msgtype).data)
                  for r in iter_raw(reader) if r.topic.endswith("/compressed")][:60]
        reader.close()
    begin = time.perf_counter()
    for image in images:
        cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])
    jpeg_ms = (time.perf_counter() - begin) / len(images) * 1e3
    per_image_ms = info.seconds / info.images * 1e3
    lines = [
        f"simulate {scenario}: {info.frames} frames x 3 cameras at {size[0]}x{size[1]}, {info.vehicles} vehicles, "
        f"{threads} thread(s)",
        f"  throughput: {info.images_per_second:.1f} camera-frames/s ({per_image_ms:.1f} ms each, JPEG and bag "
        "writing included)",
        f"  baseline:   JPEG encode alone {jpeg_ms:.1f} ms per image -> a simulated image costs "
        f"{per_image_ms / jpeg_ms:.1f}x a JPEG encode",
        "  stage time per image (summed over threads):",
    ]
    for stage in ("scene", *STAGES):
        lines.append(f"    {stage:<18} {info.stage_seconds.get(stage, 0.0) / info.images * 1e3:6.1f} ms")
    return "\n".join(lines)
