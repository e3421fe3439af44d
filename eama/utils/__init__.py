"""Small helpers every layer may use: atomic writes, key=value parsing, fault hooks, stop signals, statistics."""
