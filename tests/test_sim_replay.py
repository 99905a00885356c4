"""eval.sim_replay: validation before compute (one-line errors), outputs and their numbers."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from esl_mjx.data import lasa
from esl_mjx.data.metrics import frechet
from eval import sim_replay

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--shape", "Nope"], "unknown LASA shape 'Nope'"),
        (["--shape", "S", "--noise", "0,-0.1"], "-0.1"),
        (["--shape", "S", "--noise", "0,abc"], "comma-separated"),
        (["--shape", "S", "--batch", "0"], "--batch"),
        (["--shape", "S", "--demo", "7"], "--demo"),
        (["--shape", "S", "--noise-on", "torque"], "torque"),
    ],
)
def test_user_errors_are_one_line(tmp_path, capsys, args, needle):
    rc = sim_replay.main(args + ["--workdir", str(tmp_path / "w")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and needle in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "w" / "sim_metrics.json").exists()


def test_missing_menagerie_fails_before_compute(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path / "nowhere"))
    rc = sim_replay.main(["--shape", "S", "--workdir", str(tmp_path / "w")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "franka_emika_panda" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "w").exists()  # nothing written, not even the folder


def test_replay_writes_metrics_and_rollouts(tmp_path):
    rc = sim_replay.main(["--shape", "S", "--noise", "0,0.02", "--batch", "2", "--workdir", str(tmp_path)])
    assert rc == 0
    metrics = json.loads((tmp_path / "sim_metrics.json").read_text())
    z = np.load(tmp_path / "sim_rollouts.npz")
    demo = lasa.load("S").pos[0]
    assert z["pen"].shape == (2, 2, 1000, 2) and z["qpos"].shape == (2, 2, 1000, 7)
    np.testing.assert_allclose(z["demo"], demo, atol=1e-5)
    np.testing.assert_allclose(z["noise"], [0.0, 0.02])
    one = jax.jit(frechet)  # one trace at a time, one compile for all of them
    for i, key in enumerate(["0", "0.02"]):
        fr = [float(one(jnp.asarray(p), jnp.asarray(z["demo"]))) for p in z["pen"][i]]
        np.testing.assert_allclose(metrics["levels"][key]["frechet"], fr, rtol=1e-5)
    assert metrics["levels"]["0"]["frechet_mean"] < 0.5 < metrics["levels"]["0.02"]["frechet_mean"]
    assert metrics["levels"]["0"]["unreachable_arms"] == 0
