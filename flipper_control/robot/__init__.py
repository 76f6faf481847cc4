"""The robot description (URDF) and its forward kinematics, in plain Python (no rclpy)."""
