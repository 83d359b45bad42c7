"""rclpy node shells; the only place besides msg_adapters that imports ROS."""
