"""Starting, supervising and stopping the node graph (a small stand-in for ros2 launch), and the
record of how a trained model was made."""
