"""Playing policies against each other: deterministic episodes, formation metrics, reward probes."""
