"""The ROS 2 side of pifdi_estimators (rclpy): what the nodes of both packages share."""
