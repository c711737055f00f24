"""Bags, topics and messages: everything that moves data in and out of the graph."""
