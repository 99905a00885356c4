"""How far a policy's drawing moves when the pen it is fed back is not where its own chunk ended.

    python -m studies.arm feedback --runs DIR... --out F.json [--shape S] [--fold 0] [--points 1000]
        [--draws 8] [--sigmas 0,0.02,0.05,0.1] [--gains 1,0.6] [--seed 0]
    python -m studies.arm feedback --show F.json

On LASA a policy is fed its chunk's last point; on the arm, the pen. Each run in ``--runs`` (a LASA run of
the study: kinematic ESL, FF, FF + Ens, each holding demo ``--fold`` of ``--shape`` out) draws that demo
through :class:`~esl_mjx.sim.point_writer.PointWriter`, whose pen moves a fraction ``gain`` of the way to
each waypoint per control step and then by Gaussian noise of std ``sigma`` (LASA units), through the
study's own compiled closed loop (:meth:`esl_mjx.sim.programs.SimPrograms.closed_loop`). At gain 1 and
sigma 0 the pen is where it was asked, so the drawing is the LASA drawing (``to_lasa`` 0; tested).
Per (gain, sigma) and draw the record keeps the Fréchet distance to the demo and to the run's own LASA
drawing, both over the whole drawing (start included, as the study scores).

The two knobs separate the writer's two departures from LASA: ``sigma`` a tracking error of that size,
``gain`` < 1 the servos' lag, which smooths the drawing between waypoints. A policy whose state carries
the drawing moves little; one that restarts every chunk from the fed-back pen carries each error into
the rest of its drawing.
"""

from __future__ import annotations

import json
import os

import numpy as np

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, parser, run_cli

__all__ = ["feedback_record", "format_table", "main"]


def feedback_record(policy, params, cfg, demo: np.ndarray, sigmas, gains, draws: int, seed: int = 0) -> dict:
    """One run's record: its LASA drawing's Fréchet and, per ``gain{g}_sigma{s}``, the ``draws`` drawings'
    Fréchet to ``demo`` (``frechet``) and to that LASA drawing (``to_lasa``); the pen noise keys of ``seed``."""
    import jax
    import jax.numpy as jnp

    from esl_mjx.data.metrics import frechet
    from esl_mjx.learn.rollout import make_rollout
    from esl_mjx.sim.closed_loop import sim_queries
    from esl_mjx.sim.point_writer import PointWriter
    from esl_mjx.sim.programs import SimPrograms

    demo = jnp.asarray(demo, jnp.float32)
    q = sim_queries(demo.shape[0], policy.stride)
    lasa = make_rollout(policy, q, noisy=False)(params, demo[None, 0])[0]
    writer = PointWriter()
    loop, _ = SimPrograms(writer).closed_loop(policy, cfg, q)
    keys = jax.random.split(jax.random.key(seed), draws)
    starts = jnp.broadcast_to(demo[0], (draws, 2))
    to = jax.jit(jax.vmap(frechet, (0, None)))
    rec = {"lasa_frechet": float(frechet(lasa, demo)), "points": int(lasa.shape[0]), "levels": {}}
    for g in gains:
        for s in sigmas:
            tr = loop(params, writer.params(qpos_noise=float(s), gain=float(g)), keys, starts)
            rec["levels"][f"gain{g:g}_sigma{s:g}"] = dict(gain=float(g), sigma=float(s),
                                                           frechet=np.asarray(to(tr.pen, demo)).tolist(),
                                                           to_lasa=np.asarray(to(tr.pen, lasa)).tolist())
    return rec


def format_table(record: dict) -> str:
    """The Markdown table of a record: per run and level, the mean (min-max) Fréchet to the demo and to
    the run's LASA drawing."""
    out = ["| run | model | seed | LASA Fréchet | gain | sigma | Fréchet to the demo, mean (min-max) | "
           "to its LASA drawing, mean (max) |", "|---|---|---|---|---|---|---|---|"]
    for r in record["runs"]:
        for v in r["levels"].values():
            f, d = np.asarray(v["frechet"]), np.asarray(v["to_lasa"])
            out.append(f"| {os.path.basename(r['run'].rstrip('/'))} | {r['model']} | {r['seed']} | {r['lasa_frechet']:.2f} | "
                       f"{v['gain']:g} | {v['sigma']:g} | {f.mean():.2f} ({f.min():.2f}-{f.max():.2f}) | "
                       f"{d.mean():.2f} ({d.max():.2f}) |")
    return "\n".join(out)


def _main(argv) -> int:
    p = parser("studies.arm feedback", __doc__)
    p.add_argument("--runs", nargs="+", default=None, help="LASA run folders of the study's labels")
    p.add_argument("--out", default=None, help="the record (JSON), written once at the end")
    p.add_argument("--show", default=None, metavar="F.json", help="print the table of a kept record")
    p.add_argument("--shape", default="S")
    p.add_argument("--fold", type=int, default=0, help="the demo drawn (the runs' held-out demo)")
    p.add_argument("--points", type=int, default=1000, help="the demo's first points")
    p.add_argument("--draws", type=int, default=8)
    p.add_argument("--sigmas", default="0,0.02,0.05,0.1", help="pen noise per control step, LASA units")
    p.add_argument("--gains", default="1,0.6", help="fraction of the way to each waypoint per step, in (0, 1]")
    p.add_argument("--seed", type=int, default=0, help="the pen noise keys")
    a = p.parse_args(argv)
    if a.show:
        if not os.path.isfile(a.show):
            raise InvalidConfigError(f"--show {a.show!r}: no such record")
        with open(a.show) as f:
            print(format_table(json.load(f)))
        return 0
    if not a.runs or not a.out:
        raise InvalidConfigError("--runs and --out are needed (or --show F.json)")
    sigmas, gains = parse_floats(a.sigmas, "--sigmas"), parse_floats(a.gains, "--gains")
    if any(not 0 < g <= 1 for g in gains):
        raise InvalidConfigError(f"--gains must be in (0, 1], got {a.gains!r}")
    if a.draws < 1 or a.points < 2:
        raise InvalidConfigError(f"--draws >= 1 and --points >= 2, got {a.draws}, {a.points}")
    for r in a.runs:
        if not os.path.isfile(os.path.join(r, "config.json")):
            raise InvalidConfigError(f"--runs {r!r}: no run folder (no config.json)")
    from esl_mjx.data import lasa
    from esl_mjx.learn.run_dir import load_policy
    from esl_mjx.run.atomic_write import write_json

    demos = lasa.load(a.shape).pos.astype(np.float32)
    if not 0 <= a.fold < len(demos):
        raise InvalidConfigError(f"--fold {a.fold}: {a.shape} has demos 0..{len(demos) - 1}")
    demo = demos[a.fold, : a.points]
    runs = []
    for r in a.runs:
        policy, params, cfg = load_policy(r)
        rec = feedback_record(policy, params, cfg, demo, sigmas, gains, a.draws, a.seed)
        runs.append(dict(run=r, model=cfg.model, seed=cfg.seed, **rec))
        print(f"{r}: {cfg.model}, LASA Fréchet {rec['lasa_frechet']:.3f}", flush=True)
    out = dict(shape=a.shape, fold=a.fold, points=a.points, draws=a.draws, sigmas=sigmas, gains=gains, seed=a.seed,
               runs=runs)
    write_json(a.out, out)
    print(format_table(out))
    return 0


def main(argv=None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
