"""An image strip of a bag: the three cameras side by side at a few moments, boxes coloured by id.

Colours come from the id, so one vehicle keeps its colour across cameras and frames
(with global ids, a hand-over that kept the id keeps the colour)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from surround_reid_ros.core.errors import BagError
from surround_reid_ros.lab.evaluation.from_bags import FirstPass
from surround_reid_ros.pipeline.images import decode_image, write_image
from surround_reid_ros.pipeline.stamps import stamp_ns
from surround_reid_ros.ros.bags.bag import iter_raw, open_reader
from surround_reid_ros.ros.markers import id_rgb
from surround_reid_ros.ros.topics import (
    CAMERAS,
    GLOBAL_IDS_TOPIC,
    detections_topic,
    ground_truth_topic,
    image_topic,
    tracklets_topic,
)

SOURCES = ("gt", "detections", "tracklets", "global")
STRIP_ORDER = ("left", "front", "right")  # as the cameras sit on the car, seen from above


def id_colour(object_id: int) -> tuple[int, int, int]:
    """The id's colour (``io.markers.id_rgb``, as the markers show it) as OpenCV's BGR."""
    r, g, b = id_rgb(object_id)
    return int(255 * b), int(255 * g), int(255 * r)


def _boxes(msg, source: str) -> list[tuple[int, tuple[float, float, float, float]]]:
    if source == "gt":
        items = [(o.object_id, o.box) for o in msg.objects]
    elif source == "detections":
        items = [(-1, d.box) for d in msg.detections]
    elif source == "tracklets":
        items = [(t.local_id, t.box) for t in msg.tracklets if t.state in (1, 2)]
    else:
        items = [(t.global_id, t.box) for t in msg.tracks if t.tracklet_state in (1, 2)]
    return [(int(i), (b.x_min, b.y_min, b.x_max, b.y_max)) for i, b in items]


def _first(seen: set[tuple[str, str, int]], topic: str, msg, stamp: int) -> bool:
    """True for the first message of a (topic, camera, stamp): a run recorded while a bag played
    more than once holds each frame once per pass, and the strip draws the first, as eval scores it."""
    key = (topic, getattr(msg, "camera", ""), stamp)
    if key in seen:
        return False
    seen.add(key)
    return True


def render_strip(bag: str | Path, out: str | Path, source: str = "gt", moments: int = 4,
                 width: int = 640, boxes_bag: str | Path | None = None) -> Path:
    """Images of ``bag`` at ``moments`` stamps, three cameras a row, with the boxes of ``source``
    (read from ``boxes_bag`` when given: a recorded output beside its input bag); a frame recorded
    more than once is drawn from its first message."""
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}")
    topics = {"gt": [ground_truth_topic(c) for c in CAMERAS], "detections": [detections_topic(c) for c in CAMERAS],
              "tracklets": [tracklets_topic(c) for c in CAMERAS], "global": [GLOBAL_IDS_TOPIC]}[source]
    reader = open_reader(bag)
    try:
        stamps = sorted({raw.timestamp_ns for raw in iter_raw(reader, [image_topic("front")])})
        if not stamps:
            raise BagError(f"bag {bag} has no {image_topic('front')} images")
        picked = {stamps[int(i)] for i in np.linspace(0, len(stamps) - 1, moments)}
        images: dict[tuple[str, int], np.ndarray] = {}
        boxes: dict[tuple[str, int], list] = {}
        seen: set[tuple[str, str, int]] = set()  # a frame that comes again within the first pass: its first
        found = 0  # messages of the boxes' topics
        raws = iter_raw(reader, [image_topic(c) for c in CAMERAS] + ([] if boxes_bag else topics))
        for raw, msg in FirstPass()(raws):  # a looped replay's recording: its first pass, as eval scores it
            found += raw.topic in topics
            stamp = stamp_ns(msg.header)
            if stamp not in picked or not _first(seen, raw.topic, msg, stamp):
                continue
            if raw.topic.endswith("/compressed"):
                images[(raw.topic.split("/")[2], stamp)] = decode_image(bytes(msg.data))
            else:
                boxes.setdefault((msg.camera, stamp), []).extend(_boxes(msg, source))
    finally:
        reader.close()
    if boxes_bag is not None:
        reader = open_reader(boxes_bag)
        try:
            for raw, msg in FirstPass()(iter_raw(reader, topics)):
                found += 1
                if stamp_ns(msg.header) in picked and _first(seen, raw.topic, msg, stamp_ns(msg.header)):
                    boxes.setdefault((msg.camera, stamp_ns(msg.header)), []).extend(_boxes(msg, source))
        finally:
            reader.close()
    if not found:
        raise BagError(f"bag {boxes_bag or bag} has no {source} boxes (none of {', '.join(topics)})"
                       + ("" if boxes_bag else "; a recorded run's boxes are drawn with --boxes RUN_BAG"))
    first = next((im for im in images.values() if im is not None), None)
    tile_h = round(first.shape[0] * width / first.shape[1]) if first is not None else 0
    columns = [cam for cam in STRIP_ORDER if any(c == cam for c, _ in images)]  # the bag's cameras
    rows = []
    for stamp in sorted(picked):
        row = []
        if not any(images.get((cam, stamp)) is not None for cam in columns):
            continue
        for cam in columns:
            image = images.get((cam, stamp))
            if image is None:  # no image of this camera here, or one that does not decode: a grey tile
                tile = np.full((tile_h, width, 3), 64, np.uint8)
                what = "no image" if (cam, stamp) not in images else "image does not decode"
                cv2.putText(tile, f"{cam}: {what}", (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                            cv2.LINE_AA)
                row.append(tile)
                continue
            scale = width / image.shape[1]
            image = cv2.resize(image, (width, round(image.shape[0] * scale)), interpolation=cv2.INTER_AREA)
            for oid, (x0, y0, x1, y1) in boxes.get((cam, stamp), []):
                colour = id_colour(oid) if oid >= 0 else (0, 200, 255)
                p0, p1 = (round(x0 * scale), round(y0 * scale)), (round(x1 * scale), round(y1 * scale))
                cv2.rectangle(image, p0, p1, colour, 2)
                if oid >= 0:
                    cv2.putText(image, str(oid), (p0[0] + 2, max(12, p0[1] - 4)), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                                colour, 1, cv2.LINE_AA)
            t = (stamp - min(stamps)) / 1e9
            cv2.putText(image, f"{cam}  t={t:.2f}s  [{source}]", (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                        (255, 255, 255), 1, cv2.LINE_AA)
            row.append(image[:tile_h] if image.shape[0] >= tile_h else
                       cv2.copyMakeBorder(image, 0, tile_h - image.shape[0], 0, 0, cv2.BORDER_CONSTANT))
        rows.append(np.hstack(row))
    if not rows:
        raise BagError(f"bag {bag} has no images of the cameras {', '.join(STRIP_ORDER)}")
    return write_image(out, np.vstack(rows))
