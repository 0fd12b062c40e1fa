"""Analysis: running scenarios with every predictor observing, scoring alarms, seeded random
worlds and the benchmark over them, with its figures."""
