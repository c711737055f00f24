# All detections of one image. header.stamp is the source image's stamp,
# header.frame_id the camera's optical frame.
std_msgs/Header header
# Camera name of the rig: front, left or right.
string camera
Detection[] detections
