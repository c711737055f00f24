# One tracked vehicle in one camera at one frame (output of camera_tracker).

uint8 STATE_TENTATIVE=0  # started, not yet confirmed
uint8 STATE_TRACKED=1    # followed by its tracker this frame
uint8 STATE_OCCLUDED=2   # severely occluded (OC > T_O); id kept up to N frames
uint8 STATE_LOST=3       # removed this frame; the id will not come back
uint8 STATE_COASTING=4   # no detection for over report_unsupported frames: id kept, box the tracker's guess

# Local id, unique within the camera for the lifetime of the tracker node.
uint32 local_id
PixelBox box
# SiamRPN++ score of the chosen box, C_T.
float32 tracking_confidence
# Centre-drift overlap between consecutive frames, IoU_R (paper Eq. 1).
float32 iou_r
# Re-ID confidence C_R = C_T * IoU_R (paper Eq. 2).
float32 reid_confidence
# Largest occlusion coefficient OC = I_N / A with any other track (paper Eq. 4).
float32 occlusion_coefficient
uint8 state
# Consecutive frames spent in STATE_OCCLUDED.
uint16 frames_occluded
# Frames since the track started.
uint32 age
# True on the first frame of a track: a "new target" for the fusion node.
bool is_new
# True when the template was re-initialised from a detection this frame.
bool template_updated
WheelKeypoint front_wheel
WheelKeypoint rear_wheel
