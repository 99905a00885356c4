"""Single-task learning: the run config, the optimiser and train step, closed-loop rollout, evaluation, the pipeline."""
