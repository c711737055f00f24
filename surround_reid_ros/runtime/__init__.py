"""Starting, supervising and stopping the node graph (a small stand-in for ros2 launch)."""
