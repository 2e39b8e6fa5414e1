"""Plain reference versions of the criteria's compiled stages, for the tests only."""
