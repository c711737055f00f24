"""ROS 2 launch file for machines with ROS 2 Jazzy from apt (`ros2 launch surround_reid_ros surround_reid.launch.py`).

Equivalent to `surround-reid launch --processes`: it reads the same params file,
starts the same nodes (one process each, same names, namespaces and parameters,
the network nodes' torch threads shared out the same way: `network_threads`)
and, like the launcher, ends the whole launch when any node exits.
Arguments: params_file (default: the package's params/graph.yaml), use_sim_time.
It cannot run where ROS 2 comes from PyPI (no launch / launch_ros there).
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription
from surround_reid_ros.pipeline.graph_file import load_graph
from surround_reid_ros.ros.runtime.graph import executables, network_threads


def _nodes(context, *args, **kwargs):
    params_file = LaunchConfiguration("params_file").perform(context)
    use_sim_time = LaunchConfiguration("use_sim_time").perform(context).lower() in ("1", "true", "yes")
    graph = load_graph(params_file)
    threads = network_threads(graph)  # the CPUs shared among the network nodes, as launch --processes
    return [
        Node(
            package="surround_reid_ros",
            executable=spec.executable,
            arguments=list(spec.arguments),
            name=spec.name,
            namespace=spec.namespace,
            parameters=[str(graph.params_file), {"use_sim_time": use_sim_time},
                        *([{"threads": threads[entry.fqn]}] if entry.fqn in threads else [])],
            output="screen",
            on_exit=Shutdown(reason=f"node {spec.namespace}/{spec.name} exited"),
        )
        for spec, entry in zip(executables(graph), graph.nodes, strict=True)
    ]


def generate_launch_description() -> LaunchDescription:
    default_params = os.path.join(get_package_share_directory("surround_reid_ros"), "params", "graph.yaml")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="ROS 2 params file with a surround_reid_launch section"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="follow /clock"),
        OpaqueFunction(function=_nodes),
    ])
