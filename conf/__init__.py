"""The Hydra configuration (YAML), shipped in the wheel as the package eama.conf (pyproject.toml
maps it) so that `python -m eama.train` finds it from any folder: the one source of defaults."""
