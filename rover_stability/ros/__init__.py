"""The ROS 2 adapter: the stability_monitor node, message conversions, diagnostics, parameter
descriptors, QoS profiles, executors, the DDS environment policy and the node as a child process.
"""
