"""The standard benchmark, modelled on the paper's data: 36 sequences of 7 s at 30 fps over
three cameras (22,680 images), split 80/20 by sequence into train and test; and, on request, a
larger held-out split (``holdout``: two more seeds of every scenario, 20 sequences) that chose
nothing, for row orders that the seven test sequences are too few to tell apart."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING

from surround_reid_ros.core.progress import progress_bar
from surround_reid_ros.lab.simulation.sequence import simulate_sequence

if TYPE_CHECKING:
    import numpy as np

DURATION_S = 7.0
FPS = 30.0
SIZE = (1280, 720)

# (scenario, number of seeds); the last seed of the scenarios in TEST_SCENARIOS is the test split
_PLAN = (
    ("overtaken_left", 4), ("overtaken_right", 3), ("overtaking_left", 3), ("overtaking_right", 4),
    ("oncoming", 4), ("parking_lot", 3), ("cut_in", 4), ("stop_and_go", 4), ("crossing", 4), ("identical_pair", 3),
)
TEST_SCENARIOS = ("overtaken_left", "overtaking_right", "oncoming", "parking_lot", "cut_in", "crossing",
                  "identical_pair")
# the holdout split: these seeds of every scenario, far from the train/test seeds (0-3). Its size
# was fixed before any row was run on it, from the row-order intervals of the test split.
HOLDOUT_SEEDS = (100, 101)


@dataclass(frozen=True)
class SequenceSpec:
    name: str
    scenario: str
    seed: int
    split: str


def sequences(holdout: bool = False) -> list[SequenceSpec]:
    """The train and test sequences; with ``holdout``, the holdout split's after them."""
    out = []
    for scenario, seeds in _PLAN:
        for seed in range(seeds):
            split = "test" if scenario in TEST_SCENARIOS and seed == seeds - 1 else "train"
            out.append(SequenceSpec(f"{scenario}_{seed:02d}", scenario, seed, split))
    if holdout:
        out += [SequenceSpec(f"{scenario}_{seed:03d}", scenario, seed, "holdout")
                for scenario, _ in _PLAN for seed in HOLDOUT_SEEDS]
    return out


def simulate_hint(benchmark: str | Path, split: str) -> str:
    """The command that writes ``split`` of the benchmark at ``benchmark``, for error messages."""
    return f"run: surround-reid simulate --benchmark {benchmark}" + (" --holdout" if split == "holdout" else "")


def _one(args: tuple[SequenceSpec, str]) -> dict:
    spec, root = args
    path = Path(root) / spec.split / spec.name
    info = simulate_sequence(path, spec.scenario, spec.seed, DURATION_S, FPS, SIZE, progress=False, threads=2)
    print(f"benchmark: {spec.split}/{spec.name}: {info.images} images, {info.vehicles} vehicles, "
          f"{info.images_per_second:.1f} images/s", file=sys.stderr, flush=True)
    return {**asdict(spec), "path": str(path.relative_to(root)), "frames": info.frames, "vehicles": info.vehicles,
            "images": info.images, "gt_objects": info.gt_objects, "detections": info.detections}


def write_benchmark(root: str | Path, jobs: int | None = None, only: list[str] | None = None,
                    holdout: bool = False, progress: bool = True) -> Path:
    """Simulate every train and test sequence into root/{train,test}/NAME (``holdout``: the
    holdout split's instead, into root/holdout/NAME; ``only``: just these names, of any split);
    sequences already there are kept. Writes root/benchmark.json, every split's sequences."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    if only is not None:
        todo = [s for s in sequences(holdout=True) if s.name in only]
    else:
        todo = [s for s in sequences(holdout=True) if (s.split == "holdout") == holdout]
    todo = [s for s in todo if not (root / s.split / s.name / "metadata.yaml").exists()]
    jobs = jobs or max(1, min(len(todo), os.cpu_count() or 1))
    begin = time.monotonic()
    results = []
    if todo:
        with (ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("fork")) as pool,
              progress_bar(len(todo), "benchmark", progress, unit="sequence") as bar):
            for result in pool.map(_one, [(s, str(root)) for s in todo]):
                results.append(result)
                bar.update(1)
        print(f"benchmark: {len(todo)} sequences in {time.monotonic() - begin:.0f} s", file=sys.stderr, flush=True)
    index = root / "benchmark.json"
    previous = json.loads(index.read_text())["sequences"] if index.exists() else []
    merged = {r["name"]: r for r in previous + results}
    ordered = [merged[s.name] for s in sequences(holdout=True) if s.name in merged]
    index.write_text(json.dumps({"duration_s": DURATION_S, "fps": FPS, "size": list(SIZE),
                                 "sequences": ordered}, indent=1))
    return index


def labelled_boxes(bag: Path, every: int, min_visible: float, min_side: float) -> tuple[dict, dict]:
    """Ground-truth boxes worth learning from, per (camera, stamp): (object id, box array) lists,
    every ``every``-th frame, at least ``min_visible`` visible and ``min_side`` pixels on the shorter
    side; and the frame number of each stamp. Reads only the ground-truth topics (cheap), so that
    the crop caches decode each image once, in a second pass."""
    from collections import defaultdict

    import numpy as np

    from surround_reid_ros.ros.bags import typestore as ts
    from surround_reid_ros.ros.bags.bag import iter_raw, open_reader
    from surround_reid_ros.ros.topics import CAMERAS, ground_truth_topic

    reader = open_reader(bag)
    frame_of: dict[int, int] = {}
    boxes: dict[tuple[str, int], list] = defaultdict(list)
    try:
        for raw in iter_raw(reader, [ground_truth_topic(c) for c in CAMERAS]):
            msg = ts.deserialize(raw.data, raw.msgtype)
            frame_of.setdefault(raw.timestamp_ns, len(frame_of))
            if frame_of[raw.timestamp_ns] % every:
                continue
            for o in msg.objects:
                box = np.array([o.box.x_min, o.box.y_min, o.box.x_max, o.box.y_max], float)
                if o.visible_fraction >= min_visible and min(box[2:] - box[:2]) >= min_side:
                    boxes[(msg.camera, raw.timestamp_ns)].append((int(o.object_id), box))
    finally:
        reader.close()
    return boxes, frame_of


def labelled_images(bag: Path, boxes: dict) -> Iterator[tuple[str, int, np.ndarray, list]]:
    """The second pass of the crop caches: each camera image that has boxes in ``boxes`` (from
    ``labelled_boxes``), decoded once, as (camera, stamp, BGR image, its (object id, box) list)."""
    import numpy as np

    from surround_reid_ros.pipeline.images import decode_image
    from surround_reid_ros.ros.bags import typestore as ts
    from surround_reid_ros.ros.bags.bag import iter_raw, open_reader
    from surround_reid_ros.ros.topics import CAMERAS, camera_of, image_topic

    reader = open_reader(bag)
    try:
        for raw in iter_raw(reader, [image_topic(c) for c in CAMERAS]):
            cam = camera_of(raw.topic)
            objects = boxes.get((cam, raw.timestamp_ns))
            if objects:
                data = np.frombuffer(ts.deserialize(raw.data, raw.msgtype).data, np.uint8)
                yield cam, raw.timestamp_ns, decode_image(data), objects
    finally:
        reader.close()
