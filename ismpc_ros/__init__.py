"""ismpc_ros: IS-MPC gait generation with feasibility-driven step timing adaptation."""
