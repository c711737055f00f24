# Ground truth of one image. header.stamp is the image's stamp, header.frame_id
# the camera's optical frame.
std_msgs/Header header
string camera
GroundTruthObject[] objects
