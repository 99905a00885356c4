"""Replay a LASA demo through IK + the MJX Panda under joint noise.

``python -m eval.sim_replay --shape S --noise 0,0.005,0.01,0.02 --batch 8 --workdir DIR``

For each noise level (joint-position noise sigma in radians, at every control step; see
``--noise-on``) a batch of arms, each with its own seed, writes the demo's own waypoints
(no learned policy; :func:`esl_mjx.sim.replay.replay`). Writes, atomically:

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

from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, parser, run_cli, writable_dir
from esl_mjx.sim.replay import NOISE_ON, replay

__all__ = ["replay", "main"]


def _parser() -> argparse.ArgumentParser:
    p = parser("eval.sim_replay", __doc__)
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


def _run(argv: list[str] | None) -> None:
    args = _parser().parse_args(argv)
    from esl_mjx.data import lasa
    from esl_mjx.run.atomic_write import write_json, write_npz

    shape = lasa.resolve_name(args.shape)
    noise = parse_floats(args.noise, "--noise")
    if args.noise_on not in NOISE_ON:
        raise InvalidConfigError(f"--noise-on must be qpos, ctrl or both, got {args.noise_on!r}")
    batch = _int(args.batch, "--batch", 1, 65536)
    demo = _int(args.demo, "--demo", 0, 6)
    seed = _int(args.seed, "--seed", 0)
    lasa.dataset_dir()  # the data package, before compute
    from esl_mjx.sim.writer import require_menagerie

    require_menagerie()  # Menagerie reachable offline, before compute or the output folder
    workdir = writable_dir(args.workdir, "--workdir")
    metrics, arrays = replay(shape, noise, batch, demo=demo, seed=seed, noise_on=args.noise_on)
    write_npz(workdir / "sim_rollouts.npz", **arrays)
    write_json(workdir / "sim_metrics.json", metrics)
    for k, v in metrics["levels"].items():
        print(f"sigma={k:>6} rad  frechet={v['frechet_mean']:.3f} ± {v['frechet_std']:.3f}  unreachable={v['unreachable_arms']}")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_run, argv)


if __name__ == "__main__":
    sys.exit(main())
