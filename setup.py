"""ament_python package definition of surround_reid_ros (works with colcon and with pip)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "surround_reid_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/params", sorted(glob("params/*.yaml"))),
        (f"share/{PACKAGE}/params/defaults", sorted(glob("params/defaults/*.yaml"))),
        (f"share/{PACKAGE}/params/schema", sorted(glob("params/schema/*.json"))),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.py"))),
    ],
    package_data={PACKAGE: ["py.typed", "core/tracking/weights/*.pt", "core/tracking/weights/*.json",
                            "core/tracking/weights/*.jsonl", "core/reid/weights/*.pt",
                            "core/reid/weights/*.json", "core/reid/weights/*.jsonl"]},
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="surround_reid_ros maintainers",
    maintainer_email="maintainers@surround-reid.dev",
    description="Vehicle re-ID across the fisheye cameras of a surround-view system, as ROS 2 nodes.",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "surround-reid = surround_reid_ros.cli:main",
            # One executable per node type, for `ros2 run` / launch_ros on ROS installs.
            "sensor_monitor = surround_reid_ros.ros.runtime.node_main:sensor_monitor",
            "camera_tracker = surround_reid_ros.ros.runtime.node_main:camera_tracker",
            "fusion = surround_reid_ros.ros.runtime.node_main:fusion",
        ],
    },
)
