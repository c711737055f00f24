# Ground truth of one vehicle seen in one camera at one frame (simulator).

uint8 BODY_UNKNOWN=0
uint8 BODY_SEDAN=1
uint8 BODY_HATCHBACK=2
uint8 BODY_SUV=3
uint8 BODY_VAN=4
uint8 BODY_TRUCK=5

# Global object id, stable across frames and cameras.
uint32 object_id
uint8 body_type
# Box around the visible pixels of the object.
PixelBox box
# Visible pixels / pixels the object would cover without occluders, in [0, 1].
float32 visible_fraction
# Share of the object's (un-occluded) projection that falls outside the image, in [0, 1].
float32 truncation
WheelKeypoint front_wheel
WheelKeypoint rear_wheel
# Centre of the vehicle's ground footprint in the ego vehicle frame (ISO 8855), z = 0.
geometry_msgs/Point ground_position
# Heading of the vehicle in the ego frame, radians, counter-clockwise from x.
float32 yaw
