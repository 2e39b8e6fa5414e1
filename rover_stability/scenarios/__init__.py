"""The thesis scenarios (menu cases x tests): surfaces, joint trajectories, input time series.
"""
