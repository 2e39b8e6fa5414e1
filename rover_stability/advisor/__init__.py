"""The configuration advisor (issue 21, thesis ch. 6's future work), ROS-free: the margin's
sensitivity to the reconfigurable joints (`sensitivity`) and the joint configuration that
maximises the minimum edge margin (`configuration_advisor`)."""
