"""Shared setup of the sim-training tests; the point writer itself is :mod:`esl_mjx.sim.point_writer`.

``PointWriter`` / ``PointParams`` are re-exported for the tests that still import them from here
(``from point_writer import PointWriter``); new code imports ``esl_mjx.sim.point_writer``.
"""

from __future__ import annotations

from esl_mjx.sim.point_writer import PointParams, PointWriter

__all__ = ["PointParams", "PointWriter", "tiny_sim_setup"]


def tiny_sim_setup(queries: int = 2):
    """The small end-to-end setup the sim-training tests share: (S demos, 64-node ESL params,
    a PointWriter, a SimSetup with ``queries`` policy queries and remat on)."""
    import numpy as np

    from esl_mjx.data import lasa
    from esl_mjx.sim import training as sim_training
    from esl_mjx.learn.policies import init_policy
    from esl_mjx.learn.config import ReservoirConfig, RunConfig
    from esl_mjx.learn.training import make_optimizer
    from esl_mjx.data.windows import fit_normaliser

    demos = lasa.load("S").pos.astype(np.float32)
    cfg = RunConfig(model="esl", hidden=16, reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1))
    policy, params, _ = init_policy(cfg, fit_normaliser(demos))
    env = PointWriter()
    return demos, params, env, sim_training.SimSetup(policy, env, make_optimizer(cfg), queries, True)
