"""A synthetic surround-view world rendered through the real fisheye rig, with ground truth.

mesh: polygon meshes of vehicles, buildings and road pieces; raster: the fisheye
polygon rasteriser with a per-pixel object-id buffer; world: roads, vehicles and the
named scenarios; sensor: exposure, lens shading, noise, JPEG; ground_truth: boxes,
visibility and wheel points from the id buffer; detector: a simulated detector;
sequence: one scenario to a rosbag2 MCAP; benchmark: the standard set of sequences.
"""
