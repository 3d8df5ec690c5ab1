"""The rclpy nodes of ismpc_ros: thin layers over ismpc_ros.core and msg_adapters."""
