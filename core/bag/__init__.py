"""Recording in the rosbag2 layout with MCAP storage: writer, metadata, recovery, msg definitions."""
