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
