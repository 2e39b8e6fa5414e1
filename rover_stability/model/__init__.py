"""The rover model (numpy + a numba kernel, no ROS): parameters, frames, kinematics, attitude,
dynamics, normal forces, margins and levels; `rover_model.RoverModel` is its one entry point.
"""
