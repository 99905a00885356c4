"""The ``noise_control`` label: the kinematic ESL trained on LASA alone, with the feedback noise the arm causes.

On LASA the ESL is trained closed loop with each fed-back point (its chunk's last point, ``feedback
"rollout"``) perturbed by Gaussian noise of std ``input_noise`` per coordinate, model units. On the arm
the policy is fed the pen instead, and after a chunk of ``stride`` waypoints the pen misses that chunk's
last waypoint by the feedback error ``e_q = pen[q stride] - waypoint[q stride - 1]`` (q = 1..Q). The
control gets the feedback noise this error amounts to, measured, not guessed: the kinematic policy
draws the *training* demos on the arm at the end-to-end run's joint noise ``sigma`` and at 0 (the
same arms and keys), and::

    ms(σ)         = mean over arms and queries of |e_q|²           (LASA units², finite arms only)
    induced       = sqrt(max(ms(σ) - ms(0), 0) / 2) / scale        # per coordinate, model units
    input_noise   = sqrt(base² + induced²)

``ms(0)`` is the arm's tracking error without noise (it lags the waypoints), so ``induced`` is the
part the joint noise causes; ``/ 2``: an isotropic 2-D error of per-coordinate std ``s`` has
``E|e|² = 2 s²``; ``scale`` is the policy's normaliser (LASA units per model unit); ``base`` the
kinematic recipe's own input noise, kept (independent noises add in variance).

Equal compute (:func:`control_config`), for a kinematic recipe trained by BPTT: the control's LASA
gradient steps equal the kinematic run's LASA steps plus the end-to-end run's sim steps
(``metrics.json`` ``steps``, the steps it took, not the planned ones), its cosine stretched over them;
the ridge warm start, which both share, takes no gradient step. Not equal: FLOPs and time (a sim step
draws a batch of arms through MJX and costs far more). A ridge recipe (0 BPTT steps, ``esl_cv``) has no
steps to match: its control is the same ridge fit, λ chosen by the same inner folds, on noisy copies
of the windows at the matched ``input_noise`` (the fit is the optimum of its loss; adding BPTT would
be another recipe, not the same one with matched noise).

>>> r = matched_noise(ms_noisy=25.0, ms_clean=9.0, scale=2.0, base=0.0)
>>> r["rms_induced"], round(r["induced_std"], 4), round(r["input_noise"], 4)
(4.0, 1.4142, 1.4142)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import RunConfig

__all__ = ["MATCH_STREAM", "feedback_errors", "matched_noise", "measure_feedback_noise", "measure_feedback_noises",
           "control_config"]

MATCH_STREAM = 77  # fold_in(key(seed), 77): the measurement's arms (never the evaluation's keys)


def feedback_errors(pen: np.ndarray, waypoints: np.ndarray, stride: int) -> np.ndarray:
    """``|pen[q stride] - waypoint[q stride - 1]|²`` (B, Q) of traces ``pen`` (B, 1 + Q stride, 2), ``waypoints`` (B, Q stride, 2).

    >>> wp = np.zeros((1, 4, 2)); pen = np.zeros((1, 5, 2)); pen[0, 2] = (3.0, 4.0)
    >>> feedback_errors(pen, wp, 2).tolist()
    [[25.0, 0.0]]
    """
    pen, waypoints = np.asarray(pen, np.float64), np.asarray(waypoints, np.float64)
    seen, planned = pen[:, stride::stride], waypoints[:, stride - 1::stride]  # (B, Q, 2) each
    if seen.shape != planned.shape or not seen.shape[1]:
        raise InvalidConfigError(f"traces of {pen.shape} pen points and {waypoints.shape} waypoints do not hold "
                                 f"whole chunks of {stride}")
    return np.sum((seen - planned) ** 2, axis=-1)


def matched_noise(ms_noisy: float, ms_clean: float, scale: float, base: float) -> dict[str, float]:
    """The arithmetic of the module docstring: the measured errors and the ``input_noise`` they give."""
    if not all(math.isfinite(v) and v >= 0 for v in (ms_noisy, ms_clean, base)) or not scale > 0:
        raise InvalidConfigError(f"need finite mean squared errors >= 0, base >= 0 and scale > 0, got "
                                 f"{ms_noisy!r}, {ms_clean!r}, {base!r}, {scale!r}")
    rms_induced = math.sqrt(max(ms_noisy - ms_clean, 0.0))
    induced = rms_induced / math.sqrt(2.0) / scale
    return dict(rms_noisy=math.sqrt(ms_noisy), rms_clean=math.sqrt(ms_clean), rms_induced=rms_induced,
                scale=float(scale), induced_std=induced, base_input_noise=float(base),
                input_noise=math.sqrt(base**2 + induced**2))


def measure_feedback_noise(policy, params, cfg: RunConfig, programs, demos: np.ndarray, sigma: float,
                           arms: int, points: int, seed: int) -> dict:
    """:func:`matched_noise` of ``policy`` drawing ``demos`` (D, T, 2) (the training demos) on ``arms`` arms.

    Arm ``i`` draws demo ``i % D`` from its start for ``points`` pen points, with key
    ``split(fold_in(key(seed), MATCH_STREAM), arms)[i]``, at joint noise ``sigma`` and at 0; arms
    that diverged at either are left out of both means. (:func:`measure_feedback_noises` of one policy.)
    """
    return measure_feedback_noises([(policy, params, cfg, seed)], programs, demos, sigma, arms, points)[0]


def measure_feedback_noises(items, programs, demos: np.ndarray, sigma: float, arms: int, points: int) -> list[dict]:
    """:func:`measure_feedback_noise` of every ``(policy, params, cfg, seed)`` of ``items`` (one architecture,
    e.g. the seeds of the kinematic ESL), drawn together by one stacked program
    (:meth:`esl_mjx.sim.programs.SimPrograms.stacked_loop`)."""
    import jax
    import jax.numpy as jnp

    from esl_mjx.sim.closed_loop import sim_queries
    from esl_mjx.sim.seed_stack import stack

    demos = np.asarray(demos, np.float32)
    if not 2 <= points <= demos.shape[1] or arms < 1 or not sigma > 0:
        raise InvalidConfigError(f"need 2 <= points <= {demos.shape[1]}, arms >= 1 and sigma > 0, got "
                                 f"points={points!r}, arms={arms!r}, sigma={sigma!r}")
    policy, _, cfg, _ = items[0]
    loop = programs.stacked_loop(policy, cfg, sim_queries(points, policy.stride))
    starts = jnp.asarray(demos[np.arange(arms) % len(demos), 0])
    keys = jnp.stack([jax.random.split(jax.random.fold_in(jax.random.key(seed), MATCH_STREAM), arms)
                      for *_, seed in items])
    params = stack([p for _, p, _, _ in items])
    errs, finite = [], np.ones((len(items), arms), bool)
    for s in (sigma, 0.0):
        tr = loop(params, programs.writer.params(qpos_noise=float(s)), keys, starts)
        pen, wps = np.asarray(tr.pen), np.asarray(tr.waypoints)
        e = np.stack([feedback_errors(pen[m], wps[m], policy.stride) for m in range(len(items))])  # (S, B, Q)
        finite &= np.asarray(tr.drawn) & np.isfinite(e).all(axis=2)
        errs.append(e)
    out = []
    for m, (_, p, c, seed) in enumerate(items):
        ok = finite[m]
        if not ok.any():
            raise InvalidConfigError(f"every one of the {arms} arms of seed {seed} diverged at sigma {sigma} or 0: "
                                     "nothing to measure")
        noisy, clean = (float(e[m][ok].mean()) for e in errs)
        r = matched_noise(noisy, clean, float(np.asarray(p["norm"].scale)), c.data.input_noise)
        out.append(dict(r, sigma=float(sigma), arms=int(arms), finite_arms=int(ok.sum()), points=int(points),
                        queries=int(errs[0].shape[2]), seed=int(seed)))
    return out


def control_config(kinematic: RunConfig, input_noise: float, sim_steps: int) -> RunConfig:
    """The control's :class:`RunConfig`: the kinematic one with ``input_noise`` and ``steps + sim_steps``
    LASA steps, its cosine decaying over all of them; a ridge recipe (0 steps) with ``input_noise`` alone
    (see the module docstring).

    >>> from esl_mjx.learn.config import DataConfig, OptimiserConfig
    >>> k = RunConfig(model="esl", optimiser=OptimiserConfig(steps=200, warmup_steps=10, decay_steps=190),
    ...               data=DataConfig(input_noise=0.02))
    >>> c = control_config(k, 0.1, 17)
    >>> c.optimiser.steps, c.optimiser.decay_steps, c.data.input_noise
    (217, 207, 0.1)
    >>> r = control_config(dataclasses.replace(k, optimiser=OptimiserConfig(steps=0)), 0.1, 17)  # a ridge recipe
    >>> r.optimiser.steps, r.data.input_noise
    (0, 0.1)
    """
    if not isinstance(sim_steps, int) or sim_steps < 0:
        raise InvalidConfigError(f"the end-to-end run's steps must be an integer >= 0, got {sim_steps!r}")
    opt = kinematic.optimiser
    data = dataclasses.replace(kinematic.data, input_noise=float(input_noise))
    if opt.steps == 0:  # a ridge recipe: the same fit with the matched noise, no step to match
        return dataclasses.replace(kinematic, data=data)
    steps = opt.steps + sim_steps
    warm = min(opt.warmup_steps, steps)
    return dataclasses.replace(kinematic, data=data, optimiser=dataclasses.replace(opt, steps=steps,
                                                                                 decay_steps=max(steps - warm, 1)))
