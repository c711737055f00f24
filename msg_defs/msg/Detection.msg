# One vehicle detection in one fisheye image.

uint8 CLASS_UNKNOWN=0
uint8 CLASS_CAR=1
uint8 CLASS_VAN=2
uint8 CLASS_TRUCK=3
uint8 CLASS_BUS=4

PixelBox box
uint8 class_id
# Detector score in [0, 1].
float32 score
# Ground contact points of the front and rear wheel of the visible side.
WheelKeypoint front_wheel
WheelKeypoint rear_wheel
