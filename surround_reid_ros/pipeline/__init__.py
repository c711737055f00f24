"""What the nodes and the offline runs share: message <-> library conversions, the fusion's frame
order, and the builders that make a camera tracker or a fusion engine from its parameters. No
rclpy here, and nothing of the laboratory: a node and an ablation build the same objects."""
