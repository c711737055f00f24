"""Across cameras: gallery of appearance features (s1), ground-plane spatial constraint (s2),
the paper's ordered camera-pair rules and the engine that turns per-camera tracklets into
global ids. No rclpy here: the fusion node and the offline ablation call the same engine."""
