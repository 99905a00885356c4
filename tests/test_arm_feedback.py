"""studies.arm feedback: a policy drawn through the point writer against its own LASA drawing.

At gain 1 and sigma 0 the pen is where the policy asked, so the drawing is the LASA rollout (the
reference: :func:`esl_mjx.learn.rollout.make_rollout`, and :func:`frechet` of it to the demo); with pen
noise the draws differ from it and from each other; bad input exits 2 with nothing written."""

import dataclasses
import json

import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.data.metrics import frechet
from esl_mjx.learn.rollout import make_rollout
from esl_mjx.learn.run_dir import load_policy
from esl_mjx.sim.closed_loop import sim_queries
from studies.arm.__main__ import main as arm

pytestmark = pytest.mark.compile_bound


@pytest.fixture(scope="module")
def ff_run(tmp_path_factory):
    from esl_mjx.learn.pipeline import train_and_evaluate
    from studies.arm.config import study_config

    run = tmp_path_factory.mktemp("feedback") / "ff_0"
    train_and_evaluate(dataclasses.replace(study_config("ff", "Sshape", 0, 0, steps=2), hidden=16), run, progress=False)
    return run


def test_gain_one_without_noise_is_the_lasa_drawing(ff_run, tmp_path):
    out = tmp_path / "feedback.json"
    args = ["feedback", "--runs", str(ff_run), "--out", str(out), "--points", "145", "--draws", "3",
            "--sigmas", "0,0.1", "--gains", "1"]
    assert arm(args) == 0
    rec = json.loads(out.read_text())["runs"][0]
    demo = lasa.load("S").pos.astype(np.float32)[0, :145]
    policy, params, _ = load_policy(ff_run)
    ref = make_rollout(policy, sim_queries(145, policy.stride), noisy=False)(params, demo[None, 0])[0]
    assert np.ptp(np.asarray(ref), axis=0).max() > 1.0  # the drawing moves: the comparison is not vacuous
    assert rec["lasa_frechet"] == pytest.approx(float(frechet(ref, demo)), abs=1e-5)
    exact, noisy = rec["levels"]["gain1_sigma0"], rec["levels"]["gain1_sigma0.1"]
    assert max(exact["to_lasa"]) <= 1e-4
    assert exact["frechet"] == pytest.approx([rec["lasa_frechet"]] * 3, abs=1e-4)
    assert min(noisy["to_lasa"]) > 1e-3 and len(set(noisy["frechet"])) == 3  # noise moves each draw its own way
    table = arm(["feedback", "--show", str(out)])
    assert table == 0


@pytest.mark.parametrize("bad, match", [(["--gains", "0"], "--gains"), (["--sigmas", "-0.1"], "--sigmas"),
                                        (["--draws", "0"], "--draws"), (["--fold", "9"], "--fold")])
def test_bad_input_exits_2_and_writes_nothing(ff_run, tmp_path, capsys, bad, match):
    out = tmp_path / "f.json"
    assert arm(["feedback", "--runs", str(ff_run), "--out", str(out), "--points", "49", *bad]) == 2
    assert match in capsys.readouterr().err and not out.exists()


def test_a_folder_without_a_run_is_refused(tmp_path, capsys):
    assert arm(["feedback", "--runs", str(tmp_path), "--out", str(tmp_path / "f.json")]) == 2
    assert "no run folder" in capsys.readouterr().err
