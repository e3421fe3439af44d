"""The paper's studies as sweeps over one pool of runs: running, reading, exporting, progress."""
