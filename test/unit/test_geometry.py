"""The fisheye camera model and the rig, on the real WoodScape calibration files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from surround_reid_ros.core.geometry import FisheyeCamera, FisheyeIntrinsics
from surround_reid_ros.core.geometry.fisheye import matrix_to_quaternion_xyzw, quaternion_xyzw_to_matrix
from surround_reid_ros.core.geometry.rig import Rig, write_rig_yaml_from_woodscape
from surround_reid_ros.core.paths import params_dir

CALIB = Path(__file__).parents[1] / "data" / "woodscape_calib"
FILES = sorted(CALIB.glob("*.json"))
RIG_JSONS = {"front": CALIB / "00164_FV.json", "left": CALIB / "00165_MVL.json", "right": CALIB / "00166_MVR.json"}


@pytest.fixture(params=FILES, ids=lambda p: p.stem)
def camera(request) -> FisheyeCamera:
    return FisheyeCamera.from_woodscape_json(request.param)


def all_pixels(cam: FisheyeCamera, step: int = 7) -> np.ndarray:
    u, v = np.meshgrid(np.arange(0, cam.width, step), np.arange(0, cam.height, step))
    extra = np.array([[0, 0], [cam.width - 1, 0], [0, cam.height - 1], [cam.width - 1, cam.height - 1]])
    return np.concatenate([np.stack([u.ravel(), v.ravel()], 1), extra]).astype(float)


def test_four_real_files_are_loaded() -> None:
    assert [p.stem.split("_")[1] for p in FILES] == ["FV", "MVL", "MVR", "RV"]


def test_ground_pixel_ground_round_trip(camera: FisheyeCamera) -> None:
    x, y = np.meshgrid(np.linspace(-30, 30, 241), np.linspace(-30, 30, 241))
    ground = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    uv, valid = camera.project(ground)
    assert valid.sum() > 5000  # the ground is widely visible
    back = camera.pixel_to_ground(uv[valid])
    assert np.abs(back - ground[valid]).max() < 1e-3


def test_pixel_ray_pixel_round_trip_to_the_corners(camera: FisheyeCamera) -> None:
    uv = all_pixels(camera)
    rays = camera.pixel_to_ray(uv)
    assert np.allclose(np.linalg.norm(rays, axis=1), 1.0)
    theta = np.degrees(np.arccos(rays[:, 2]))
    assert theta.max() > 100.0  # corners are past 100 degrees off-axis: beyond what cv2.fisheye handles
    again, in_lens = camera.project_camera(rays * 7.5)
    assert in_lens.all()
    assert np.abs(again - uv).max() < 1e-6


def test_pixel_to_ground_is_nan_above_the_horizon(camera: FisheyeCamera) -> None:
    uv = all_pixels(camera, step=13)
    up = camera.pixel_to_ray(uv, frame="vehicle")[:, 2] > 0
    assert up.any() and not up.all()  # every camera of the rig sees both sky and ground
    ground = camera.pixel_to_ground(uv)
    assert np.isnan(ground[up]).all()
    assert np.isfinite(ground[~up]).all() and np.allclose(ground[~up, 2], 0.0)


def test_points_behind_the_lens_are_not_valid(camera: FisheyeCamera) -> None:
    behind = camera.camera_to_vehicle(np.array([[0.0, 0.0, -3.0], [0.1, 0.0, -3.0]]))
    _, valid = camera.project(behind)
    assert not valid.any()


def test_rig_directions() -> None:
    rig = Rig.from_woodscape_jsons(RIG_JSONS)
    checks = {"front": [10.0, 0.0, 0.0], "left": [2.0, 6.0, 0.0], "right": [2.0, -6.0, 0.0]}
    for cam, point in checks.items():
        uv, valid = rig[cam].project(np.array([point]))
        assert valid[0], cam
    # the front camera sees a point straight ahead on the image's vertical centre line
    uv, _ = rig["front"].project(np.array([[15.0, 0.0, 0.0]]))
    assert abs(uv[0, 0] - rig["front"].intrinsics.cx) < 30
    # the left camera does not see a point far to the right
    _, valid = rig["left"].project(np.array([[2.0, -8.0, 0.0]]))
    assert not valid[0]


def test_kannala_brandt_round_trip_through_camera_info(camera: FisheyeCamera) -> None:
    info = camera.to_camera_info(frame_id="cam_optical_frame", stamp_ns=1_500_000_000)
    assert info.distortion_model == "equidistant" and len(info.d) == 4
    assert (info.header.stamp.sec, info.header.stamp.nanosec) == (1, 500_000_000)
    kb = FisheyeCamera.from_camera_info(info, (camera.rotation, camera.translation))
    uv = all_pixels(camera, step=11)
    rays = camera.pixel_to_ray(uv)
    uv_kb, _ = kb.project_camera(rays)
    assert np.abs(uv_kb - uv).max() < 1.0  # the fitted Kannala-Brandt lens is within a pixel everywhere
    # and a Kannala-Brandt camera survives to_camera_info -> from_camera_info exactly
    kb2 = FisheyeCamera.from_camera_info(kb.to_camera_info(), (matrix_to_quaternion_xyzw(kb.rotation),
                                                               kb.translation))
    assert np.allclose(kb2.intrinsics.rho_coeffs, kb.intrinsics.rho_coeffs, rtol=1e-9, atol=1e-9)
    assert np.allclose(kb2.rotation, kb.rotation)


def test_camera_info_must_be_fisheye(camera: FisheyeCamera) -> None:
    info = camera.to_camera_info()
    info.distortion_model = "plumb_bob"
    with pytest.raises(ValueError, match="equidistant"):
        FisheyeCamera.from_camera_info(info, (np.eye(3), np.zeros(3)))


def test_crop_moves_only_the_principal_point(camera: FisheyeCamera) -> None:
    crop = camera.with_intrinsics(camera.intrinsics.cropped(0, 123, 1280, 720))
    points = np.array([[8.0, 1.0, 0.5], [3.0, 4.0, 0.0], [2.0, -4.0, 1.0]])
    uv_full, _ = camera.project(points)
    uv_crop, _ = crop.project(points)
    assert np.allclose(uv_crop, uv_full - [0, 123])
    with pytest.raises(ValueError):
        camera.intrinsics.cropped(0, 300, 1280, 720)


def test_quaternions() -> None:
    rng = np.random.default_rng(0)
    for q in rng.normal(size=(20, 4)):
        r = quaternion_xyzw_to_matrix(q)
        assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
        assert np.allclose(quaternion_xyzw_to_matrix(matrix_to_quaternion_xyzw(r)), r)


@pytest.mark.parametrize("size", [(1280, 966), (1280, 720)])
def test_shipped_rig_files_carry_the_calibration(size: tuple[int, int], tmp_path: Path) -> None:
    shipped = Rig.from_yaml(params_dir() / f"rig_woodscape_{size[0]}x{size[1]}.yaml")
    assert shipped.names == ("front", "left", "right")
    regenerated = tmp_path / "rig.yaml"
    write_rig_yaml_from_woodscape(RIG_JSONS, regenerated, size=size)
    assert Rig.from_yaml(regenerated).cameras.keys() == shipped.cameras.keys()
    top = (966 - size[1]) // 2
    points = np.array([[6.0, 2.0, 0.0], [1.0, 5.0, 0.3], [1.5, -5.0, 0.2], [12.0, -3.0, 1.0]])
    for cam, path in RIG_JSONS.items():
        original = FisheyeCamera.from_woodscape_json(path)
        assert shipped[cam].width == size[0] and shipped[cam].height == size[1]
        uv_o, _ = original.project(points)
        uv_s, _ = shipped[cam].project(points)
        assert np.allclose(uv_s, uv_o - [0, top], atol=1e-9), cam


def test_ground_jacobian_grows_with_distance() -> None:
    cam = FisheyeCamera.from_woodscape_json(RIG_JSONS["front"])
    jac = cam.ground_jacobian(np.array([[5.0, 0.0], [15.0, 0.0]]))
    scale = np.abs(np.linalg.det(jac))
    assert scale[1] > 4 * scale[0]  # a pixel covers much more ground far away


def test_intrinsics_reject_a_non_increasing_lens() -> None:
    with pytest.raises(ValueError):
        FisheyeIntrinsics(100, 100, 50, 50, 1.0, (0.0, -1.0), "radial_poly")


def test_a_lens_scaled_with_its_image_projects_the_full_size_pixels_scaled() -> None:
    """A stream resized on the way: the rig's lens scaled to the image puts every point at the
    full-size pixel scaled (pixel centres: (x + 0.5) s - 0.5), and back; a crop is no scaling."""
    from surround_reid_ros.core.geometry.fisheye import image_scale
    from surround_reid_ros.core.geometry.rig import load_rig

    rig = load_rig((1280, 720))
    points = np.array([[8.0, 1.0, 0.0], [3.0, 4.0, 0.5], [-2.0, 5.0, 0.0], [1.0, -4.0, 0.2]])
    for name in rig.names:
        cam = rig[name]
        half = cam.with_intrinsics(cam.intrinsics.scaled(640, 360))
        uv, ok = cam.project(points)
        uv_half, ok_half = half.project(points)
        assert (ok == ok_half).all()
        assert np.allclose((uv[ok] + 0.5) * 0.5 - 0.5, uv_half[ok], atol=1e-9)
        assert np.allclose(half.pixel_to_ground(uv_half[ok]), cam.pixel_to_ground(uv[ok]), atol=1e-6)
    assert image_scale((640, 360), (1280, 720)) == (0.5, 0.5)
    assert image_scale((1920, 1080), (1280, 720)) == (1.5, 1.5)
    assert image_scale((640, 480), (1280, 720)) is None and image_scale((1280, 600), (1280, 720)) is None
    # crops of a few pixels are no resize (a 1 % tolerance took them for one), nor is a size of 0
    assert image_scale((1270, 720), (1280, 720)) is None and image_scale((1280, 960), (1280, 966)) is None
    assert image_scale((427, 240), (1280, 720)) is not None and image_scale((0, 0), (1280, 720)) is None


def test_a_rig_file_whose_numbers_make_no_camera_is_refused(tmp_path) -> None:
    """A zero quaternion or an aspect of 0 made every ground point NaN, without a word."""
    import yaml

    from surround_reid_ros.core.geometry.rig import Rig
    from surround_reid_ros.core.paths import params_dir

    shipped = yaml.safe_load((params_dir() / "rig_woodscape_1280x720.yaml").read_text())
    for key, value, said in (("quaternion_xyzw", [0, 0, 0, 0], "is no rotation"), ("aspect_ratio", 0.0, "not positive"),
                             ("width", 0, "not positive"), ("cx_offset", float("nan"), "not finite")):
        data = yaml.safe_load(yaml.safe_dump(shipped))
        data["/**"]["ros__parameters"]["rig"]["left"][key] = value
        path = tmp_path / f"{key}.yaml"
        path.write_text(yaml.safe_dump(data))
        with pytest.raises(ValueError, match=f"camera left: a bad entry .*{said}"):
            Rig.from_yaml(path)


def test_matrix_to_quaternion_round_trips_half_turns_and_any_rotation() -> None:
    """The audit: a half turn about (1, -1, 0) came back as one about (1, 1, 0): the signs came
    from the off-diagonal differences, all 0 at w = 0."""
    from surround_reid_ros.core.geometry.fisheye import matrix_to_quaternion_xyzw, quaternion_xyzw_to_matrix

    rng = np.random.default_rng(4)
    axes = [np.array(a, float) / np.linalg.norm(a) for a in ((1, -1, 0), (0, 1, -1), (1, -2, 3), (1, 0, 0),
                                                               (0, 0, 1))]
    quaternions = [np.array([*a, 0.0]) for a in axes] + list(rng.normal(size=(200, 4)))
    for q in quaternions:
        m = quaternion_xyzw_to_matrix(q)
        back = quaternion_xyzw_to_matrix(matrix_to_quaternion_xyzw(m))
        assert np.allclose(back, m, atol=1e-9), q
