"""Vehicle re-identification across the fisheye cameras: attention-BDBnet, its training and feature extraction."""
