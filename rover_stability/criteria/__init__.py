"""Peer stability criteria next to the thesis margin (Force-Angle, static, energy, dynamic
margins) and the time-to-tip predictor, on the model's output (no ROS).
"""
