# Global ids for one processed image of one camera. header.stamp is the source
# image's stamp, header.frame_id the camera's optical frame.
std_msgs/Header header
string camera
# Frame of GlobalTrack.ground_position (the ego vehicle frame, ISO 8855).
string ground_frame_id
GlobalTrack[] tracks
