# The node graph of surround_reid_ros and every node's parameters (ROS 2 params file).
# `surround-reid launch` and launch/surround_reid.launch.py both start what
# surround_reid_launch names; each node reads its own /<namespace>/<name> section.
# Types are strict, as in ROS 2: write 1.0 for a double, 1 for an integer.

surround_reid_launch:
  ros__parameters:
    namespace: /surround_reid
    nodes: [sensor_monitor]
    sensor_monitor:
      type: sensor_monitor

/surround_reid/sensor_monitor:
  ros__parameters:
    cameras: [front, left, right]   # string array: cameras of the rig to watch
    sync_queue_size: 30             # integer: messages kept per topic waiting for a stamp partner
    diagnostics_period: 1.0         # double, s: between /diagnostics messages
    stall_timeout: 2.0              # double, s: an input silent this long is reported
