"""kinestream: streaming biomechanics and ride-safety analysis on ROS 2.

The computations are in :mod:`kinestream.core` (plain numpy, no ROS); the
ROS 2 nodes in :mod:`kinestream.nodes` are thin adapters over them.
"""
