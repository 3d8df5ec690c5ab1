"""ROS-free numeric core of ismpc_ros: LIP, footstep plans, IS-MPC, feasibility and STA.

Nothing in this package imports rclpy or message packages; the ROS nodes are thin layers over it.
"""
