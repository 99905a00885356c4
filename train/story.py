"""The whole story in one command, offline on a small CPU: learn S, write it with a Panda.

    python -m train.story --workdir runs/story

1. trains an ESL on LASA ``Sshape`` (a small CPU default: 1000 reservoir nodes; the model's
   recipe, a ridge warm start and 200 BPTT steps of the closed-loop loss; ``--nodes 5000`` is
   the paper's size) through ``esl_mjx.learn.pipeline.train_and_evaluate`` (run dir ``WORKDIR/train``);
2. deploys it on the simulated Panda (dm_control suite task ``panda_write``, mink IK,
   closed loop on the observed pen) without and with joint noise;
3. writes ``WORKDIR/story.json`` (training and deployment metrics, timings),
   ``WORKDIR/story.mp4`` (the noisy deployment, ink and ghosted demo) and ``story.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.run.atomic_write import write_json
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, run_cli, writable_dir

__all__ = ["story_config", "run_story", "main"]


def story_config(shape: str = "Sshape", seed: int = 0, nodes: int = 1000, steps: int = 200):
    """The ESL config of the story: the model's default with a smaller reservoir and budget."""
    from train.configs import get_config

    if nodes < 10 or steps < 0:
        raise InvalidConfigError(f"--nodes {nodes} must be >= 10 and --steps {steps} >= 0")
    cfg = get_config("esl", shape, seed)
    return dataclasses.replace(
        cfg, n_nodes=nodes, steps=steps, decay_steps=max(steps - cfg.warmup_steps, 1),
        checkpoint_every=max(steps, 1), noise_scales=(0.0, 1.0), noise_repeats=1, latency_repeats=10,
    )  # fmt: skip


def run_story(workdir, *, shape: str = "Sshape", seed: int = 0, nodes: int = 1000, steps: int = 200,
              noise: float = 0.005, width: int = 320, height: int = 240, every: int = 4,
              progress: bool = True) -> dict:  # fmt: skip
    """Runs the three acts (see the module docstring); returns the story summary."""
    import tasks
    from esl_mjx.learn.pipeline import train_and_evaluate
    from eval.policy import evaluate, load_run
    from eval.render import _ghost, render_video

    wd = writable_dir(str(workdir), "--workdir")
    shape = tasks.resolve_task("panda_write", shape)
    t0 = time.perf_counter()
    trained = train_and_evaluate(story_config(shape, seed, nodes, steps), wd / "train", progress=progress)
    t_train = time.perf_counter() - t0
    loaded = load_run(wd / "train")
    deploy = {f"{sigma:g}": evaluate(loaded, shape, sigma, seed, demo=0) for sigma in (0.0, noise)}
    t_deploy = time.perf_counter() - t0 - t_train
    episode = deploy[f"{noise:g}"][0]
    video = render_video(episode.qpos[None], str(wd / "story.mp4"), ghost=_ghost(shape, 0),
                         png=str(wd / "story.png"), width=width, height=height, every=every, progress=progress)
    summary = {
        "shape": shape, "seed": seed, "nodes": nodes, "steps": steps, "joint_noise": noise,
        "train": {k: trained[k] for k in ("frechet_mean", "latency_ms", "train_seconds", "noise_sweep", "device")},
        "sim": {sigma: result for sigma, (_, result) in deploy.items()},
        "video": {"path": str(wd / "story.mp4"), "png": str(wd / "story.png"), "size": [width, height], **video},
        "seconds": {"train": t_train, "deploy": t_deploy, "render": video["seconds"],
                    "total": time.perf_counter() - t0},
    }  # fmt: skip
    write_json(wd / "story.json", summary)
    return summary


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m train.story", description=__doc__.split("\n\n")[0])
    p.add_argument("--workdir", default="runs/story")
    p.add_argument("--shape", default="Sshape")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--nodes", type=int, default=1000, help="reservoir nodes (paper: 5000)")
    p.add_argument("--steps", type=int, default=200, help="BPTT fine-tune steps after the warm start")
    p.add_argument("--noise", default="0.005", help="joint noise sigma (rad) of the deployment")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--every", type=int, default=4, help="control steps per video frame")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: list[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    (noise,) = parse_floats(args.noise, "--noise")
    if args.width % 2 or args.height % 2 or min(args.width, args.height) < 16 or args.every < 1:
        raise InvalidConfigError(f"--width/--height {args.width}x{args.height} must be even and >= 16, --every >= 1")
    s = run_story(args.workdir, shape=args.shape, seed=args.seed, nodes=args.nodes, steps=args.steps,
                  noise=noise, width=args.width, height=args.height, every=args.every,
                  progress=not args.no_progress)  # fmt: skip
    clean, noisy = s["sim"]["0"], s["sim"][f"{noise:g}"]
    print(f"{s['shape']}: model Fréchet {s['train']['frechet_mean']:.2f} (closed loop, no arm); on the Panda "
          f"{clean['frechet']:.2f} (no noise), {noisy['frechet']:.2f} (joint noise {noise:g} rad); "
          f"video {s['video']['path']}; {s['seconds']['total']:.0f} s in all")


if __name__ == "__main__":
    sys.exit(run_cli(main))
