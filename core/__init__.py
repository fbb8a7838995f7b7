"""Computations of kinestream: plain Python and numpy, never rclpy."""
