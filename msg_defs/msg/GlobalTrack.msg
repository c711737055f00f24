# A tracklet with its globally consistent vehicle id (output of fusion).

uint8 RULE_NONE=0          # no association tried yet
uint8 RULE_KNOWN=1         # local id already mapped: id carried over
uint8 RULE_NEW_ID=2        # no admissible candidate passed the threshold
uint8 RULE_SAME_CAMERA=3   # outer side of left/right camera: matched within the camera
uint8 RULE_LEFT_FRONT=4    # new in left camera, matched against front
uint8 RULE_FRONT_LEFT=5    # new on the left side of front camera, matched against left
uint8 RULE_FRONT_RIGHT=6   # new on the right side of front camera, matched against right
uint8 RULE_RIGHT_FRONT=7   # new in right camera, matched against front
uint8 RULE_LEFT_RIGHT=8    # new on the outer side of left, matched against right's outer side (rear overlap)
uint8 RULE_RIGHT_LEFT=9    # new on the outer side of right, matched against left's outer side (rear overlap)

uint32 global_id
string camera
uint32 local_id
PixelBox box
# Ground-plane position (wheel-point midpoint) in ground_frame_id, z = 0;
# NaN when the wheel points do not reach the ground.
geometry_msgs/Point ground_position
# Appearance score s1 = ln(1/D_F + 1), spatial score s2 = ln(1/D_K + 1),
# fused s = (alpha*s1 + beta*s2)/(alpha+beta) of the association that gave the
# id (paper Eqs. 5-7); NaN when no association was scored.
float32 s1
float32 s2
float32 s
uint8 rule
# The tracklet's state and C_R, copied for consumers that only read global ids.
uint8 tracklet_state
float32 reid_confidence
