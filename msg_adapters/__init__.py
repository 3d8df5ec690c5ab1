"""Conversions between ROS 2 messages and ``ismpc_ros.core`` types.

This package is the only place where ROS message classes meet the ROS-free
core: it will hold the functions that turn incoming messages into core types
and core results back into outgoing messages (filled in by later work).
"""
