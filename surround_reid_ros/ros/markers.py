"""The fusion's global ids as RViz / Foxglove markers on the ground plane.

Each camera frame's vehicles with a ground position become a disc where their wheels stand and
a label with the global id above it, coloured by the id (the colour the image strips give it),
in the fusion's ground frame. Each camera has its own namespace, and each frame replaces the
camera's markers (DELETEALL of the namespace first), so a vehicle seen by two cameras shows two
discs of one colour where the ids agree, and a vehicle that left is gone with its camera's next
frame; ``lifetime_s`` clears what a camera that stops leaves behind.
"""

from __future__ import annotations

import colorsys
import math
from collections.abc import Iterable
from typing import Any

DISC_DIAMETER_M = 2.0  # about a car's width: the wheels' mean is the footprint's centre, its heading unknown
DISC_HEIGHT_M = 0.2
LABEL_HEIGHT_M = 1.8  # above the ground
LABEL_SIZE_M = 0.8


def id_rgb(object_id: int) -> tuple[float, float, float]:
    """A colour per id, 0..1 RGB, golden-ratio hues so that consecutive ids differ."""
    hue = (object_id * 0.61803398875) % 1.0
    return colorsys.hsv_to_rgb(hue, 0.85, 1.0)


def vehicle_markers(camera: str, header: Any, tracks: Iterable[Any], frame_id: str,
                    lifetime_s: float = 0.5) -> Any:
    """visualization_msgs/MarkerArray of one camera frame's GlobalTracks (those with a global id
    and a finite ground position), stamped with the frame's header stamp."""
    from builtin_interfaces.msg import Duration
    from visualization_msgs.msg import Marker, MarkerArray

    out = MarkerArray()
    clear = Marker(ns=camera, action=Marker.DELETEALL)
    clear.header.stamp, clear.header.frame_id = header.stamp, frame_id
    out.markers.append(clear)
    sec, nanosec = divmod(round(lifetime_s * 1e9), 1_000_000_000)
    lifetime = Duration(sec=int(sec), nanosec=int(nanosec))  # 0: no expiry (the next frame's DELETEALL clears)
    shown = 0  # marker ids count the frame's vehicles: the DELETEALL above makes them unique enough,
    for track in tracks:  # where ids made of local ids (up to 2^32) alias in int32
        p = track.ground_position
        if not track.global_id or not (math.isfinite(p.x) and math.isfinite(p.y)):
            continue
        shown += 1
        r, g, b = id_rgb(int(track.global_id))
        for kind, z, scale in ((Marker.CYLINDER, DISC_HEIGHT_M / 2, (DISC_DIAMETER_M, DISC_DIAMETER_M, DISC_HEIGHT_M)),
                               (Marker.TEXT_VIEW_FACING, LABEL_HEIGHT_M, (0.0, 0.0, LABEL_SIZE_M))):
            m = Marker(ns=camera, id=2 * shown - 2 + (kind == Marker.TEXT_VIEW_FACING), type=kind,
                       action=Marker.ADD, lifetime=lifetime, frame_locked=False)
            m.header.stamp, m.header.frame_id = header.stamp, frame_id
            m.pose.position.x, m.pose.position.y, m.pose.position.z = float(p.x), float(p.y), z
            m.pose.orientation.w = 1.0
            m.scale.x, m.scale.y, m.scale.z = scale
            m.color.r, m.color.g, m.color.b = float(r), float(g), float(b)
            m.color.a = 0.6 if kind == Marker.CYLINDER else 1.0
            if kind == Marker.TEXT_VIEW_FACING:
                m.text = str(track.global_id)
            out.markers.append(m)
    return out
