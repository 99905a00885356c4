"""The whole story, offline on a small CPU: learn a LASA shape, then write it with a simulated Panda.

1. trains the config (an ESL: :func:`train.configs.story.story_config` shrinks the model's
   default) through :func:`esl_mjx.learn.pipeline.train_and_evaluate` (run dir ``WORKDIR/train``);
2. deploys it on the ``panda_write`` task (mink IK, closed loop on the observed pen), demo 0,
   without and with joint noise (:mod:`tasks.policy_runner`);
3. writes ``WORKDIR/story.json`` (training and deployment metrics, timings),
   ``WORKDIR/story.mp4`` (the noisy deployment, ink and ghosted demo, 640x480 from the view where
   the letter reads) and ``story.png``.
"""

from __future__ import annotations

import os
import time
from typing import Any

from esl_mjx.learn.config import RunConfig
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.cli import writable_dir

__all__ = ["run_story"]


def run_story(cfg: RunConfig, workdir: str | os.PathLike, *, noise: float = 0.005, width: int = 640,
              height: int = 480, every: int = 4, progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """Runs the three acts (see the module docstring) for ``cfg`` (its shape a task name); returns
    the story summary written to ``story.json``. The video is ``width`` x ``height`` from the default
    view (:data:`tasks.physics.DEFAULT_VIEW`, where the letter reads as written). A missing Menagerie
    Panda is a :class:`~esl_mjx.errors.MenagerieModelMissingError` before anything is written."""
    from esl_mjx.sim.writer import require_menagerie

    require_menagerie()  # the arm of act 2 is there offline, before any folder, training or other import
    from esl_mjx.learn.pipeline import train_and_evaluate
    from tasks.physics import DEFAULT_VIEW
    from tasks.policy_runner import evaluate, load_run
    from tasks.rollout_video import demo_ghost, render_video

    wd = writable_dir(str(workdir), "--workdir")
    t0 = time.perf_counter()
    trained = train_and_evaluate(cfg, wd / "train", progress=progress)
    t_train = time.perf_counter() - t0
    loaded = load_run(wd / "train")
    deploy = {f"{sigma:g}": evaluate(loaded, cfg.shape, sigma, cfg.seed, demo=0) for sigma in (0.0, noise)}
    t_deploy = time.perf_counter() - t0 - t_train
    episode = deploy[f"{noise:g}"][0]
    video = render_video(episode.qpos[None], str(wd / "story.mp4"), ghost=demo_ghost(cfg.shape, 0),
                         png=str(wd / "story.png"), width=width, height=height, camera=DEFAULT_VIEW, every=every,
                         progress=progress)
    summary = {
        "shape": cfg.shape, "seed": cfg.seed, "nodes": cfg.reservoir.n_nodes, "steps": cfg.optimiser.steps,
        "joint_noise": noise,
        "train": {k: trained[k] for k in ("frechet_mean", "latency_ms", "train_seconds", "noise_sweep", "device")},
        "sim": {sigma: result for sigma, (_, result) in deploy.items()},
        "video": {"path": str(wd / "story.mp4"), "png": str(wd / "story.png"), "size": [width, height], **video},
        "seconds": {"train": t_train, "deploy": t_deploy, "render": video["seconds"],
                    "total": time.perf_counter() - t0},
    }  # fmt: skip
    write_json(wd / "story.json", summary)
    return summary
