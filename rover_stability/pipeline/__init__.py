"""The pipeline shared by the node and the offline tools (no ROS): configuration, input stage,
level policy, the orchestrator, stamps (int ns), payloads and the node's ROS-free settings.
"""
