"""The tools behind the CLI: evaluate (offline, no DDS), replay, report, demo and bench.
"""
