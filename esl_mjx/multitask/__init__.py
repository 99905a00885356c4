"""The multi-task model (character image -> ResNet, pen -> MLP, self-attention), its config, training,
evaluation and pipeline (``pipeline.train_and_evaluate``), the run directory and the sweep of Table 2."""
