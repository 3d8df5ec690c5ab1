"""Conversions between ROS 2 messages and ismpc_ros.core types.

Every conversion is a pair of plain functions (core -> message, message -> core), round-trip
tested; nodes call them and stay thin. Only standard message packages are used.
"""
