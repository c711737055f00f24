# All tracklets of one camera for one processed image. header.stamp is the
# source image's stamp, header.frame_id the camera's optical frame.
std_msgs/Header header
string camera
Tracklet[] tracklets
