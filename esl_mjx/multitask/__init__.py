"""The multi-task model (character image -> ResNet, pen -> MLP, self-attention), its training and evaluation."""
