"""The reservoir, the Echo State Layer and the baselines (ESN, FF, temporal ensembling) behind one Policy interface."""
