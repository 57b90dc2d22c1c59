"""The ROS 2 shell around the core: message conversion and the model-server node (imports rclpy)."""
