"""The stability supervisor: a cmd_vel governor acting on the stability margin (no ROS)."""
