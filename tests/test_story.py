"""The story command end to end on a tiny budget: train, deploy under noise, metrics, video."""

import dataclasses
import json

import pytest

from esl_mjx.run.cli import run_cli
from train import story
from train.configs.story import story_config


def test_story_config_shrinks_only_the_budget():
    cfg = story_config("S", 0, nodes=200, steps=30)  # an alias resolves to the task's name
    assert (cfg.model, cfg.shape, cfg.reservoir.n_nodes, cfg.optimiser.steps, cfg.optimiser.decay_steps) == (
        "esl", "Sshape", 200, 30, 20)
    from train.configs import get_config

    default = get_config("esl", "Sshape", 0)
    opt, ev = default.optimiser, default.evaluation
    assert dataclasses.replace(
        cfg, checkpoint_every=default.checkpoint_every,
        reservoir=dataclasses.replace(cfg.reservoir, n_nodes=default.reservoir.n_nodes),
        optimiser=dataclasses.replace(cfg.optimiser, steps=opt.steps, decay_steps=opt.decay_steps),
        evaluation=dataclasses.replace(cfg.evaluation, noise_scales=ev.noise_scales, noise_repeats=ev.noise_repeats,
                                       latency_repeats=ev.latency_repeats)) == default


@pytest.mark.parametrize("argv,message", [
    (["--noise", "-1"], "--noise value -1.0 must be finite and ≥ 0"),
    (["--width", "33"], "must be even"),
    (["--shape", "Omega"], "unknown task 'Omega'"),
    (["--nodes", "3"], "--nodes 3 must be >= 10"),
])  # fmt: skip
def test_user_errors_exit_2_with_one_line(argv, message, tmp_path, capsys):
    assert run_cli(story.main, ["--workdir", str(tmp_path / "w"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not (tmp_path / "w" / "train").exists()  # refused before training


def test_story_end_to_end_tiny(tmp_path, capsys):
    import mediapy

    wd = tmp_path / "story"
    argv = ["--workdir", str(wd), "--nodes", "50", "--steps", "2", "--noise", "0.01",
            "--width", "64", "--height", "48", "--every", "250", "--no-progress"]
    assert run_cli(story.main, argv) == 0
    s = json.loads((wd / "story.json").read_text())
    assert set(s["sim"]) == {"0", "0.01"} and s["sim"]["0.01"]["joint_noise"] == 0.01
    for r in s["sim"].values():
        assert r["steps"] == 1008 and r["queries"] == 21 and 0 <= r["mean_reward"] <= 1
    assert s["sim"]["0"]["frechet"] != s["sim"]["0.01"]["frechet"]  # the noise reached the arm
    assert mediapy.read_video(wd / "story.mp4").shape == (6, 48, 64, 3)  # frames 0, 250, ..., 1000, 1008
    assert mediapy.read_image(wd / "story.png").shape == (48, 64, 3)
    assert (wd / "train" / "metrics.json").is_file()
    assert "on the Panda" in capsys.readouterr().out


@pytest.mark.parametrize("root", ["empty", None])
def test_missing_menagerie_stops_the_story_before_anything_is_written(root, tmp_path):
    """Offline without the Panda (MENAGERIE_ROOT an empty folder, or unset with an empty cache), the
    command stops at once: exit 2, one line naming the model and the fix, no workdir. The cache and
    download address point nowhere, so the check cannot fetch anything."""
    import os
    import pathlib
    import subprocess
    import sys
    import time

    (tmp_path / "empty").mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("MENAGERIE_")}
    env |= {"JAX_PLATFORMS": "cpu", "MENAGERIE_CACHE_DIR": str(tmp_path / "cache"),
            "MENAGERIE_BASE_URL": "http://127.0.0.1:9/nowhere"}  # the discard port: nothing to download
    if root is not None:
        env["MENAGERIE_ROOT"] = str(tmp_path / root)
    wd = tmp_path / "story"
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "train.story", "--workdir", str(wd)], env=env, capture_output=True,
                       text=True, timeout=120, cwd=pathlib.Path(__file__).resolve().parents[1])
    seconds = time.perf_counter() - t0
    err = p.stderr.strip().splitlines()
    assert p.returncode == 2, p.stderr
    assert len(err) == 1 and err[0].startswith("error: ") and "franka_emika_panda" in err[0], err
    assert "set MENAGERIE_ROOT" in err[0] and "mujoco_menagerie prefetch" in err[0], err
    assert not wd.exists() and not (tmp_path / "cache" / "models").exists()
    assert seconds < 60, seconds  # imports and the check only: the smallest training takes minutes
