"""What the first BPTT updates do to the warm start's fit: the training loss on fixed noise draws, step by step.

The recipe (:mod:`esl_mjx.multitask.recipe_selection`) fine-tunes from the ridge warm start and reads
only the validation Fréchet every 100 steps. This follows the updates themselves: on the recipe's
inner fold (the last training demo of every shape set aside; :class:`InnerFold`, the same warm start),
``max(at)`` updates of one optimiser at a constant rate, and after each update listed in ``at`` the
recipe's objective (:func:`esl_mjx.multitask.training.loss_fn`: teacher-forced chunk MSE with input
noise on the fed-back points) on ``draws`` *fixed* noise draws, so that the step's own noise draw does
not hide a change of a few percent. As in the recipe, gradients are clipped to the run's global norm
and the modules ``run.optimiser.module_lr`` freezes stay put. Optimisers: optax's ``adam`` (the recipe's AdamW
without weight decay or warm-up; the recipe's warm-up makes its second update run at a tenth of the
peak) and ``sgd``.

Adam's first update is ``-lr · m̂₁/(√v̂₁ + ε) = -lr · sign(g)`` per coordinate: every trained coordinate
moves by about ``lr`` whatever its gradient, while SGD moves it by ``lr · g``. The record keeps the
mean and largest absolute move of the trained coordinates after the last update, and the largest
move of the frozen ones (0). Update ``i`` draws its input noise from ``fold_in(key(seed + 1), i)``;
the fixed draws are ``split(key(seed), draws)``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.training import scale_by_module
from esl_mjx.multitask import training as mtt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.recipe_selection import InnerFold

__all__ = ["OPTIMIZERS", "parse_spec", "probe_steps"]

OPTIMIZERS = {"adam": optax.adam, "sgd": optax.sgd}


def parse_spec(spec: str) -> tuple[str, float]:
    """``"adam:1e-4"`` → ``("adam", 0.0001)``: an optimiser of :data:`OPTIMIZERS` and a rate ≥ 0.

    >>> parse_spec("sgd:0.01")
    ('sgd', 0.01)
    """
    name, _, lr = spec.partition(":")
    try:
        rate = float(lr)
    except ValueError:
        rate = -1.0
    if name not in OPTIMIZERS or not rate >= 0:
        raise InvalidConfigError(f"optimiser {spec!r}: want NAME:RATE with NAME in {sorted(OPTIMIZERS)} and RATE >= 0")
    return name, rate


def _moves(a, b, mask: list[bool]) -> tuple[float, float, float]:
    """(mean and max |b - a| over the leaves not masked, max over the masked ones)."""
    d = [np.abs(np.asarray(y) - np.asarray(x)).ravel() for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b))]
    moved = np.concatenate([x for x, m in zip(d, mask) if not m])
    held = [x.max() for x, m in zip(d, mask) if m and x.size]
    return float(moved.mean()), float(moved.max()), float(max(held, default=0.0))


def probe_steps(cfg: MultiTaskConfig, lam: float, specs: list[tuple[str, float]], at: tuple[int, ...],
                draws: int = 4, seed: int = 0) -> dict:
    """``{"validation_demo", "draws", "at", "warm_start": {"loss", "val_frechet"}, "runs": {"name:lr": {...}}}``
    for ``cfg`` at λ ``lam`` (nothing left to choose: :func:`esl_mjx.multitask.pipeline.chosen_config`);
    each run holds ``loss`` (one per entry of ``at``), ``val_frechet`` after the last update and the moves."""
    if not at or min(at) < 1 or list(at) != sorted(set(at)) or draws < 1:
        raise InvalidConfigError(f"at {at!r}, draws {draws}: want increasing update counts >= 1 and draws >= 1")
    run, inner = cfg.run, InnerFold.last_of_run(cfg, lam)
    sub, graphdef, fixed, warm = inner.sub, inner.graphdef, inner.fixed, inner.warm()
    frozen = scale_by_module({k: 0.0 for k, f in run.optimiser.module_lr if f == 0.0})
    mask = [not np.any(x) for x in jax.tree.leaves(frozen.update(jax.tree.map(jnp.ones_like, warm), optax.EmptyState())[0])]
    cut = mtt.cuts_w_gradient(run)

    def loss(trainable, key):
        return mtt.loss_fn(trainable, fixed, graphdef, run.model, sub.inputs, sub.targets, sub.images, key,
                           run.data.input_noise, run.data.noise_from_window, cut)

    fixed_keys = jax.random.split(jax.random.key(seed), draws)
    fixed_loss = jax.jit(lambda t: jnp.mean(jax.lax.map(lambda k: loss(t, k), fixed_keys)))
    out = {"validation_demo": inner.v, "draws": draws, "at": list(at),
           "warm_start": {"loss": float(fixed_loss(warm)), "val_frechet": inner.score(warm)}, "runs": {}}
    for name, lr in specs:
        tx = optax.chain(optax.clip_by_global_norm(run.optimiser.clip_norm), OPTIMIZERS[name](lr))

        @jax.jit
        def step(trainable, opt_state, key):
            grads = frozen.update(jax.grad(loss)(trainable, key), optax.EmptyState())[0]
            updates, opt_state = tx.update(grads, opt_state, trainable)
            updates = frozen.update(updates, optax.EmptyState())[0]
            return optax.apply_updates(trainable, updates), opt_state

        trainable, opt_state, losses = warm, tx.init(warm), []
        for i in range(max(at)):
            trainable, opt_state = step(trainable, opt_state, jax.random.fold_in(jax.random.key(seed + 1), i))
            if i + 1 in at:
                losses.append(float(fixed_loss(trainable)))
        mean_move, max_move, frozen_move = _moves(warm, trainable, mask)
        out["runs"][f"{name}:{lr!r}"] = {"optimizer": name, "lr": lr, "loss": losses,
                                         "val_frechet": inner.score(trainable), "mean_abs_move": mean_move,
                                         "max_abs_move": max_move, "frozen_max_move": frozen_move}
    return out
