"""Thin rclpy adapters: messages in, library call, messages out."""
