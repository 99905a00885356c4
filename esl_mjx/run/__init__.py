"""Run plumbing: atomic writes, checkpoints, run directories."""
