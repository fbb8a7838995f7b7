"""Recordings in the rosbag2 layout with MCAP storage: writer, reader, metadata, recovery."""
