# Where one wheel of a vehicle touches the ground, in image pixels.
# The fusion node lifts these points to the ground plane through the camera
# model (paper Sec. 3.2, spatial constraint).

uint8 VISIBILITY_UNKNOWN=0   # not estimated / not labelled; u, v are meaningless
uint8 VISIBILITY_OUTSIDE=1   # projects outside the image (truncated)
uint8 VISIBILITY_OCCLUDED=2  # inside the image but hidden by another object
uint8 VISIBILITY_VISIBLE=3   # inside the image and seen

float32 u
float32 v
# Detector / tracker confidence in [0, 1]; 1.0 for ground truth.
float32 confidence
uint8 visibility
