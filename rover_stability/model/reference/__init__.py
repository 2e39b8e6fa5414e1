"""Independent references the model is tested against: the plain link-by-link recursion of the
thesis's listing and a Pinocchio model of the rover (tests and benchmarks only).
"""
