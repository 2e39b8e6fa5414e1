"""rosbag2 (MCAP) I/O through rosbags and mcap: the typestore with rover_stability_msgs, input bags,
the thesis bags, the incremental recorder and bag comparison.
"""
