"""Plain reference versions of pipeline stages, for the tests only."""
