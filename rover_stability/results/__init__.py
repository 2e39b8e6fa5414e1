"""What a cycle publishes, ROS-free: the message field mapping, the results table (CSV) and the
QoS of every topic.
"""
