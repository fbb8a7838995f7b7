"""ROS 2 nodes: thin rclpy adapters over kinestream.core."""
