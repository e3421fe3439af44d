"""One training run of both teams: the Experiment, its collector, callbacks, guards and statistics."""
