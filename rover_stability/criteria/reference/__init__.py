"""Plain reference versions of the criteria, for the tests only."""
