"""What a run leaves on disk: checkpoints, metrics, provenance and the run folder's rules."""
