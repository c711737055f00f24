# The node graph of surround_reid_ros and every node's parameters (ROS 2 params file).
# `surround-reid launch` and launch/surround_reid.launch.py both start what
# surround_reid_launch names; each node reads its own /<namespace>/<name> section.
# Types are strict, as in ROS 2: write 1.0 for a double, 1 for an integer.

surround_reid_launch:
  ros__parameters:
    namespace: /surround_reid
    nodes: [sensor_monitor, tracker_front, tracker_left, tracker_right, fusion]
    sensor_monitor:
      type: sensor_monitor
    tracker_front:
      type: camera_tracker
    tracker_left:
      type: camera_tracker
    tracker_right:
      type: camera_tracker
    fusion:
      type: fusion

/surround_reid/sensor_monitor:
  ros__parameters:
    cameras: [front, left, right]   # string array: cameras of the rig to watch
    sync_queue_size: 30             # integer: messages kept per topic waiting for a stamp partner
    diagnostics_period: 1.0         # double, s: between /diagnostics messages
    stall_timeout: 2.0              # double, s: an input silent this long is reported
    rig_file: ""                    # string: camera_info is checked against this rig; keep it the fusion's
    calibration_tolerance_px: 2.0   # double, px: camera_info this far from the rig's lens is a WARN
    publish_tf_static: true         # bool: the rig's camera poses on /tf_static (transient local)

# Camera trackers: SiamRPN++ (the shipped light weights) with the quality evaluation mechanism.
# Every parameter of camera_tracker, at its default: params/defaults/camera_tracker.yaml; these set the
# camera and the tracking step's hyper-parameters (eval-tracker takes the same as --context-amount ...
# --scale-lr). The offline runs (ablate, tune-tracker, tune-fusion) read these sections too.
/surround_reid/tracker_front:
  ros__parameters:
    camera: front
    context_amount: 0.5     # double: SiamRPN++ tracking step, pysot's siamrpn_r50_l234_dwxcorr
    penalty_k: 0.05         # double: scale and ratio change penalty
    window_influence: 0.42  # double: cosine window weight
    scale_lr: 0.38          # double: size smoothing learning rate
/surround_reid/tracker_left:
  ros__parameters:
    camera: left
    context_amount: 0.5     # double: SiamRPN++ tracking step, pysot's siamrpn_r50_l234_dwxcorr
    penalty_k: 0.05         # double: scale and ratio change penalty
    window_influence: 0.42  # double: cosine window weight
    scale_lr: 0.38          # double: size smoothing learning rate
/surround_reid/tracker_right:
  ros__parameters:
    camera: right
    context_amount: 0.5     # double: SiamRPN++ tracking step, pysot's siamrpn_r50_l234_dwxcorr
    penalty_k: 0.05         # double: scale and ratio change penalty
    window_influence: 0.42  # double: cosine window weight
    scale_lr: 0.38          # double: size smoothing learning rate

# Fusion: attention-BDBnet gallery (s1), ground-plane spatial constraint (s2) and the paper's
# ordered camera-pair rules -> /surround_reid/global_ids. Every parameter, at its default:
# params/defaults/fusion.yaml; the image sides default to the rig's overlap geometry (negative = computed).
/surround_reid/fusion:
  ros__parameters:
    cameras: [front, left, right]
