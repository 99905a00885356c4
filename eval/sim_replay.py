"""Replay a LASA demo through IK + the MJX Panda under joint noise.

``python -m eval.sim_replay --shape S --noise 0,0.005,0.01,0.02 --batch 8 --workdir DIR``

For each noise level (joint-position noise sigma in radians, at every control step; see
``--noise-on``) a batch of arms, each with its own seed, writes the demo's own waypoints
(no learned policy). Writes, atomically:

- ``DIR/sim_metrics.json``: per level the Fréchet distance of each pen trace to the demo
  (LASA units) with mean/std, and the count of arms flagged unreachable;
- ``DIR/sim_rollouts.npz``: ``pen`` (levels, batch, T, 2), ``demo`` (T, 2),
  ``qpos`` (levels, batch, T, 7), ``noise`` (levels,).

All arguments are validated before any compute; a user error exits with status 2 and
one line on stderr.
"""

from __future__ import annotations

import argparse
import sys
import time

from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, run_cli, writable_dir

__all__ = ["replay", "main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m eval.sim_replay", description=__doc__.splitlines()[0])
    p.add_argument("--shape", required=True, help="LASA shape name or alias (S, CShape, Worm, ...)")
    p.add_argument("--noise", default="0,0.005,0.01,0.02", help="comma-separated sigmas in radians")
    p.add_argument("--noise-on", default="qpos", help="qpos (joint positions), ctrl (actuator targets) or both")
    p.add_argument("--batch", default="8", help="arms per noise level (each its own seed)")
    p.add_argument("--demo", default="0", help="demo index 0..6")
    p.add_argument("--seed", default="0", help="base PRNG seed")
    p.add_argument("--workdir", required=True, help="output folder")
    return p


def _int(text: str, flag: str, lo: int, hi: int | None = None) -> int:
    try:
        v = int(text)
    except ValueError:
        raise InvalidConfigError(f"{flag} must be an integer, got {text!r}") from None
    if v < lo or (hi is not None and v > hi):
        raise InvalidConfigError(f"{flag} must be in [{lo}, {hi if hi is not None else 'inf'}], got {v}")
    return v


def replay(shape: str, noise: list[float], batch: int, *, demo: int = 0, seed: int = 0, noise_on: str = "qpos"):
    """Library entry point: returns ``(metrics dict, arrays dict)`` of the replay."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from esl_mjx.data import lasa
    from esl_mjx.sim import writer
    from esl_mjx.data.metrics import frechet

    data = lasa.load(shape)
    waypoints = data.pos[demo].astype(np.float32)  # (T, 2)
    env = writer.get_writer(writer.default_config())
    writer.check_waypoints(env.config.mapping, waypoints)
    wps = jnp.asarray(np.broadcast_to(waypoints, (batch,) + waypoints.shape))
    keys = jax.random.split(jax.random.key(seed), batch)
    fr_fn = jax.jit(jax.vmap(frechet, (0, None)))
    pens, qposs, levels = [], [], {}
    t0 = time.perf_counter()
    for sigma in noise:
        qn, cn = (sigma if noise_on in ("qpos", "both") else 0.0), (sigma if noise_on in ("ctrl", "both") else 0.0)
        tr = env.replay(env.params(qpos_noise=qn, ctrl_noise=cn), keys, wps)
        fr = np.asarray(fr_fn(tr.pen, jnp.asarray(waypoints)))
        pens.append(np.asarray(tr.pen))
        qposs.append(np.asarray(tr.qpos))
        levels[f"{sigma:g}"] = dict(
            sigma=sigma, frechet=fr.tolist(), frechet_mean=float(fr.mean()), frechet_std=float(fr.std()),
            unreachable_arms=int(np.asarray(tr.unreachable).any(1).sum()),
            invalid_waypoint_arms=int(np.asarray(tr.invalid_waypoint).any(1).sum()),
        )  # fmt: skip
    c = env.config
    metrics = dict(
        shape=data.name, demo=demo, batch=batch, seed=seed, noise_on=noise_on, steps=len(waypoints),
        ctrl_dt=c.ctrl_dt, substeps=c.substeps, ik_iterations=c.ik_iterations, board_scale_m=c.mapping.scale,
        levels=levels, seconds=time.perf_counter() - t0,
    )  # fmt: skip
    arrays = dict(pen=np.stack(pens), demo=waypoints, qpos=np.stack(qposs), noise=np.asarray(noise))
    return metrics, arrays


def _run(argv: list[str] | None) -> None:
    args = _parser().parse_args(argv)
    from esl_mjx.data import lasa
    from esl_mjx.run.atomic_write import write_json, write_npz

    shape = lasa.resolve_name(args.shape)
    noise = parse_floats(args.noise, "--noise")
    if args.noise_on not in ("qpos", "ctrl", "both"):
        raise InvalidConfigError(f"--noise-on must be qpos, ctrl or both, got {args.noise_on!r}")
    batch = _int(args.batch, "--batch", 1, 65536)
    demo = _int(args.demo, "--demo", 0, 6)
    seed = _int(args.seed, "--seed", 0)
    workdir = writable_dir(args.workdir, "--workdir")
    lasa.dataset_dir()  # the data package, before compute
    import robots

    robots.panda_spec()  # Menagerie reachable offline, before compute
    metrics, arrays = replay(shape, noise, batch, demo=demo, seed=seed, noise_on=args.noise_on)
    write_npz(workdir / "sim_rollouts.npz", **arrays)
    write_json(workdir / "sim_metrics.json", metrics)
    for k, v in metrics["levels"].items():
        print(f"sigma={k:>6} rad  frechet={v['frechet_mean']:.3f} ± {v['frechet_std']:.3f}  unreachable={v['unreachable_arms']}")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_run, argv)


if __name__ == "__main__":
    sys.exit(main())
