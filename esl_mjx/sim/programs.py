"""The programs a process compiles for the arm: built once by the caller, passed to every run.

``jit`` compiles per static argument, and the train step's static argument, a
:class:`~esl_mjx.sim.training.SimSetup`, holds closures (the policy, the optimiser) that every run
rebuilds, so two runs of one architecture would compile twice. A :class:`SimPrograms` keeps the
first setup built for each *structure* (architecture, drawing length, remat, optimiser) and the
first evaluation closed loop for each (architecture, length), all on one writer; later runs of
the same structure reuse them, with their own arrays as arguments. Its lifetime is the caller's:
``train.sim`` builds one per process (``--seed 0,1,2``: one compile), a test one per module.

:meth:`SimPrograms.stacked_loop` is the closed loop over several policies of one architecture at once
(seeds stacked on a leading axis, :mod:`esl_mjx.sim.seed_stack`): one compile for every seed, where
each seed's own loop compiles again (its reservoir's ELL width is its own).
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import optax

from esl_mjx.learn.config import RunConfig
from esl_mjx.models.policy import Policy
from esl_mjx.sim.closed_loop import make_closed_loop
from esl_mjx.sim.config import SimConfig
from esl_mjx.sim.seed_stack import gather_traced
from esl_mjx.sim.training import SimSetup, batch_loss, train_step

__all__ = ["SimPrograms", "architecture"]


def architecture(cfg: RunConfig) -> tuple:
    """What a policy's compiled program depends on beyond its arrays (the fixed parts are arguments)."""
    return cfg.model, cfg.reservoir.n_nodes, cfg.hidden, cfg.readout.kind, cfg.ens_period, cfg.ens_m


def _scores(pen, demo, dt):
    from esl_mjx.data import metrics

    return metrics.frechet(pen, demo), metrics.mean_squared_jerk(pen, dt), metrics.dtw_velocity(pen, demo, dt)


class SimPrograms:
    """One writer and the jitted programs of the runs on it (see the module docstring).

    Attributes:
      writer: the :class:`~esl_mjx.sim.writer.Writer` (or a stand-in with its pure reset/step).
      train_step: ``jit(train_step)``, the state donated; ``setup`` static.
      batch_loss: ``jit(batch_loss)`` (the fixed validation batch of ``select_batch``).
      scores: ``jit(vmap(frechet, jerk, dtw_velocity))`` of pen traces against their demos, at ``dt``.
    """

    def __init__(self, writer: Any):
        self.writer = writer
        self.train_step = jax.jit(train_step, static_argnames="setup", donate_argnums=0)
        self.batch_loss = jax.jit(batch_loss, static_argnames="setup")
        self._setups: dict[tuple, SimSetup] = {}
        self.scores = jax.jit(jax.vmap(_scores, in_axes=(0, 0, None)), static_argnums=2)
        self._loops: dict[tuple, tuple[Callable, Callable]] = {}
        self._stacked: dict[tuple, Callable] = {}

    def train_setup(self, config: SimConfig, policy: Policy, tx: optax.GradientTransformation,
                    queries: int) -> SimSetup:
        """The :class:`SimSetup` of ``config``'s train step: the first one built for its structure."""
        key = (architecture(config.run), queries, config.remat, config.lr_peak, config.steps, config.warmup_steps,
               config.lr_floor, config.weight_decay, config.clip_norm, config.train_modules)
        return self._setups.setdefault(key, SimSetup(policy, self.writer, tx, queries, config.remat))

    def closed_loop(self, policy: Policy, cfg: RunConfig, queries: int) -> tuple[Callable, Callable]:
        """``(loop, scores)`` for evaluating a policy of ``cfg``'s architecture over ``queries`` queries:
        :func:`~esl_mjx.sim.closed_loop.make_closed_loop` and ``jit(vmap(frechet, jerk, dtw_velocity))``."""
        key = (architecture(cfg), queries)
        if key not in self._loops:
            self._loops[key] = (make_closed_loop(policy, self.writer, queries), self.scores)
        return self._loops[key]

    def stacked_loop(self, policy: Policy, cfg: RunConfig, queries: int) -> Callable:
        """``(params (S, ...), wparams, rngs (S, B), starts (B, 2)) -> SimTrace`` with (S, B, ...) leaves: the
        closed loop of :meth:`closed_loop` for S stacked policies of ``cfg``'s architecture (the writer's
        parameters and the starts shared), traced with the gather matvec (:func:`~esl_mjx.sim.seed_stack.stack`)."""
        key = (architecture(cfg), queries)
        if key not in self._stacked:  # a loop of its own: closed_loop's may have traced with another matvec
            arms = make_closed_loop(policy, self.writer, queries)
            self._stacked[key] = jax.jit(gather_traced(jax.vmap(arms, in_axes=(0, None, 0, None))))
        return self._stacked[key]
