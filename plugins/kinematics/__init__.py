"""Kinematics plugins: forward and inverse kinematics per robot arm."""
