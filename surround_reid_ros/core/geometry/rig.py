"""The surround-view rig: named fisheye cameras on the ego vehicle, loaded from params/ YAML,
from WoodScape calibration JSON, or from sensor_msgs/CameraInfo plus poses.

Rig files use the ROS 2 parameter layout (``/**: ros__parameters: rig: ...``) so that
nodes can read them like any params file. Numbers are the calibration's own; a
smaller image is described as a crop (``crop_left``, ``crop_top``) of the calibrated
one, which moves the principal point and nothing else.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from surround_reid_ros.core.geometry.fisheye import FisheyeCamera, FisheyeIntrinsics, quaternion_xyzw_to_matrix
from surround_reid_ros.core.paths import params_dir
from surround_reid_ros.core.yaml_file import read_yaml

WOODSCAPE_NAMES = {"FV": "front", "MVL": "left", "MVR": "right", "RV": "rear"}


@dataclass(frozen=True)
class Rig:
    name: str
    cameras: dict[str, FisheyeCamera]

    def __getitem__(self, camera: str) -> FisheyeCamera:
        try:
            return self.cameras[camera]
        except KeyError:
            raise KeyError(f"rig {self.name!r} has no camera {camera!r} (it has {', '.join(self.cameras)})") from None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.cameras)

    # -- loading -------------------------------------------------------------------
    @classmethod
    def from_yaml(cls, path: str | Path) -> Rig:
        path = Path(path)
        data = read_yaml(path, "rig file")
        cam = ""
        try:
            rig = data["/**"]["ros__parameters"]["rig"]
            cameras = {}
            for cam in rig["cameras"]:
                c = rig[cam]
                _check_camera_entry(c)
                intrinsics = FisheyeIntrinsics.woodscape(c["calib_width"], c["calib_height"], c["k"],
                                                         c["cx_offset"], c["cy_offset"], c["aspect_ratio"])
                intrinsics = intrinsics.cropped(c.get("crop_left", 0), c.get("crop_top", 0), c["width"], c["height"])
                cameras[cam] = FisheyeCamera(cam, intrinsics, _rotation(c["quaternion_xyzw"]), c["translation"])
        except (KeyError, TypeError, ValueError) as exc:
            where = f", camera {cam}" if cam else ""
            what = f"no entry {exc}" if isinstance(exc, KeyError) else f"a bad entry ({exc})"
            raise ValueError(f"rig file {path}{where}: {what}; expected /**: ros__parameters: rig: {{cameras: "
                             "[...], <camera>: {calib_width, calib_height, k, ...}} as params/rig_*.yaml") from None
        return cls(rig.get("name", path.stem), cameras)

    @classmethod
    def from_woodscape_jsons(cls, paths: Mapping[str, str | Path], name: str = "woodscape") -> Rig:
        """Cameras from WoodScape JSON files, keyed by the rig's camera names."""
        return cls(name, {cam: FisheyeCamera.from_woodscape_json(p, name=cam) for cam, p in paths.items()})

    @classmethod
    def from_camera_infos(cls, infos: Mapping[str, Any], extrinsics: Mapping[str, tuple[Any, Any]],
                          name: str = "camera_info") -> Rig:
        """Cameras from CameraInfo messages (equidistant) and (rotation, translation) poses."""
        return cls(name, {cam: FisheyeCamera.from_camera_info(msg, extrinsics[cam], name=cam)
                          for cam, msg in infos.items()})


def _rotation(q: Any) -> np.ndarray:
    return quaternion_xyzw_to_matrix(q)


def _check_camera_entry(c: Mapping[str, Any]) -> None:
    """Numbers that would make every ground point NaN without a word: a rotation of no length,
    an aspect or an image side that is not positive, anything not finite."""
    numbers = [c["calib_width"], c["calib_height"], c["width"], c["height"], c["aspect_ratio"], c["cx_offset"],
               c["cy_offset"], *c["k"], *c["quaternion_xyzw"], *c["translation"]]
    values = np.asarray(numbers, float)
    if not np.isfinite(values).all():
        raise ValueError("a number that is not finite")
    if min(c["calib_width"], c["calib_height"], c["width"], c["height"]) <= 0:
        raise ValueError("an image side that is not positive")
    if float(c["aspect_ratio"]) <= 0:
        raise ValueError(f"aspect_ratio {c['aspect_ratio']} is not positive")
    if len(c["quaternion_xyzw"]) != 4 or np.linalg.norm(np.asarray(c["quaternion_xyzw"], float)) < 1e-6:
        raise ValueError(f"quaternion_xyzw {list(c['quaternion_xyzw'])} is no rotation")
    if len(c["translation"]) != 3:
        raise ValueError(f"translation {list(c['translation'])} is not x, y, z")


def write_rig_yaml_from_woodscape(
    jsons: Mapping[str, str | Path],
    out: str | Path,
    name: str = "woodscape",
    size: tuple[int, int] | None = None,
    comment: str = "",
) -> Path:
    """Copy WoodScape calibration numbers into a rig file, optionally for a centred crop ``size``.

    The JSON numbers are written unchanged; a crop is recorded as ``crop_left`` /
    ``crop_top`` so the loader moves the principal point, the one honest change.
    """
    body: dict[str, Any] = {"name": name, "cameras": list(jsons)}
    for cam, path in jsons.items():
        data = json.loads(Path(path).read_text())
        intr, extr = data["intrinsic"], data["extrinsic"]
        calib_w, calib_h = int(intr["width"]), int(intr["height"])
        width, height = size or (calib_w, calib_h)
        if width > calib_w or height > calib_h:
            raise ValueError(f"{path}: cannot crop {calib_w}x{calib_h} to {width}x{height}")
        body[cam] = {
            "source": f"{Path(path).name} ({data.get('name', '?')})",
            "model": intr["model"],
            "k": [intr["k1"], intr["k2"], intr["k3"], intr["k4"]],
            "aspect_ratio": intr["aspect_ratio"],
            "cx_offset": intr["cx_offset"],
            "cy_offset": intr["cy_offset"],
            "calib_width": calib_w,
            "calib_height": calib_h,
            "width": width,
            "height": height,
            "crop_left": (calib_w - width) // 2,
            "crop_top": (calib_h - height) // 2,
            "quaternion_xyzw": list(extr["quaternion"]),
            "translation": list(extr["translation"]),
        }
    text = yaml.safe_dump({"/**": {"ros__parameters": {"rig": body}}}, sort_keys=False, default_flow_style=None)
    header = "".join(f"# {line}\n" if line else "#\n" for line in comment.strip().splitlines()) if comment else ""
    out = Path(out)
    out.write_text(header + text)
    return out


def shipped_rig_file(size: tuple[int, int]) -> Path | None:
    """The package's WoodScape rig file at ``size`` (params/rig_woodscape_WxH.yaml), if it ships one."""
    path = params_dir() / f"rig_woodscape_{size[0]}x{size[1]}.yaml"
    return path if path.exists() else None


def load_rig(size: tuple[int, int]) -> Rig:
    """The WoodScape rig at ``size``: a shipped rig file, else a centred crop of the calibrated image."""
    shipped = shipped_rig_file(size)
    if shipped is not None:
        return Rig.from_yaml(shipped)
    full = Rig.from_yaml(params_dir() / "rig_woodscape_1280x966.yaml")
    w, h = size
    cams = {}
    for name, cam in full.cameras.items():
        intr = cam.intrinsics
        if w > intr.width or h > intr.height:
            raise ValueError(f"image size {w}x{h} is larger than the calibrated {intr.width}x{intr.height}")
        cams[name] = cam.with_intrinsics(intr.cropped((intr.width - w) // 2, (intr.height - h) // 2, w, h))
    return Rig(full.name, cams)


def camera_summary(name: str, cam: FisheyeCamera) -> str:
    """One line about a rig camera: size, pose, how far off-axis its corners look, and how well a
    Kannala-Brandt model fits its lens (what a rig file's reader checks first)."""
    f, _k, err = cam.intrinsics.fit_kannala_brandt()
    corners = np.array([[0, 0], [cam.width - 1, 0], [0, cam.height - 1], [cam.width - 1, cam.height - 1]], float)
    theta = np.degrees(np.arccos(cam.pixel_to_ray(corners)[:, 2])).max()
    axis = cam.rotation[:, 2]
    return (f"{name:<6} {cam.width}x{cam.height}  at ({cam.translation[0]:.2f}, {cam.translation[1]:.2f}, "
            f"{cam.translation[2]:.2f}) m  looking ({axis[0]:+.2f}, {axis[1]:+.2f}, {axis[2]:+.2f})  "
            f"corners {theta:.1f} deg off-axis  Kannala-Brandt fit f={f:.1f}px, worst {err:.2f}px")
