"""Plain reference versions of the criteria and their compiled stages (the peer criteria in
numpy, the time to tip), for the tests only."""
