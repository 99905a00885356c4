"""train.sim and bench.sim_throughput refuse what would fail mid-run: exit 2, one line naming the value, nothing written.

The cases ``tests/test_bad_input.py`` does not cover: a bad σ list (``--eval-noise``), an infinite
noise scale, a drawing longer than the demos (1000 points), bad writer knobs, and a batch (or the fixed
selection batch) that does not split over the devices, the last on 2 forced CPU devices in one subprocess.
"""

import json
import os
import pathlib
import subprocess
import sys

import pytest

import bench.sim_throughput
import train.sim

ROOT = pathlib.Path(__file__).resolve().parents[1]
SIM = ["--shape", "S", "--mode", "end_to_end", "--workdir"]

# (id, argv after --workdir DIR, needle in the one stderr line)
CASES = [
    ("eval-noise-parse", ["--eval-noise", "0,x"], "'0,x'"),
    ("eval-noise-nan", ["--eval-noise", "0,nan"], "nan"),
    ("eval-noise-neg", ["--eval-noise", "0,-0.5"], "-0.5"),
    ("eval-noise-and-no-eval", ["--eval-noise", "0", "--no-arm-eval"], "--eval-noise '0'"),
    ("noise-inf", ["--noise", "inf"], "noise=inf"),
    ("segment-too-long", ["--segments", "--points", "1001"], "points=1001"),
    ("kinematic-too-long", ["--mode", "kinematic", "--points", "1200"], "points=1200"),
    ("ik-iterations", ["--ik-iterations", "0"], "ik_iterations=0"),
    ("timestep", ["--timestep", "0.003"], "timestep=0.003"),
]


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip() and "warp" not in ln.lower()]
    assert len(lines) == 1 and "Traceback" not in err, err[-1500:]
    return lines[0]


@pytest.mark.parametrize("argv,needle", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_train_sim_refuses_before_any_folder(tmp_path, capsys, argv, needle):
    wd = tmp_path / "run"
    assert train.sim.main([*SIM, str(wd), *argv]) == 2
    assert needle in _one_line(capsys.readouterr().err)
    assert not wd.exists()


def test_good_values_reach_the_config():
    args = train.sim._parser().parse_args([*SIM, "w", "--eval-noise", "0, 0.005,0.02", "--ik-iterations", "1",
                                           "--timestep", "0.005"])
    over = train.sim._overrides(args)
    assert over["eval_noise"] == (0.0, 0.005, 0.02)
    from train.configs.sim import default_config

    assert default_config(**over).writer_overrides == dict(ik_iterations=1, timestep=0.005)
    assert default_config().writer_overrides == dict(ik_iterations=2, timestep=0.002)  # the reference writer


@pytest.mark.parametrize("argv,needle", [(["--points", "49,1001"], "'49,1001'"), (["--remat", "yes"], "'yes'"),
                                         (["--timesteps", "0.003"], "0.003"), (["--batches", "64,0"], "'64,0'")])
def test_throughput_bench_refuses_before_compute(tmp_path, capsys, argv, needle):
    out = tmp_path / "t.json"
    assert bench.sim_throughput.main([*argv, "--json", str(out)]) == 2
    assert needle in _one_line(capsys.readouterr().err)
    assert not out.exists()


_TWO_DEVICES = r"""
import contextlib, io, json, sys
import jax
assert len(jax.devices()) == 2, jax.devices()
import bench.sim_throughput, train.sim
tmp = sys.argv[1]
out = {}
for cid, main, argv in [
    ("batch", train.sim.main, ["--shape", "S", "--mode", "end_to_end", "--workdir", tmp + "/a", "--batch", "3"]),
    ("select", train.sim.main, ["--shape", "S", "--mode", "end_to_end", "--workdir", tmp + "/b", "--batch", "4",
                                "--select-batch", "3"]),
    ("bench", bench.sim_throughput.main, ["--batches", "64,3", "--points", "49", "--json", tmp + "/t.json"]),
]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(argv)
    out[cid] = (rc, err.getvalue())
print(json.dumps(out))
"""


def test_a_batch_that_does_not_split_over_the_devices(tmp_path):
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONPATH=str(ROOT),
               XLA_FLAGS=os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2")
    r = subprocess.run([sys.executable, "-c", _TWO_DEVICES, str(tmp_path)], env=env, capture_output=True, text=True,
                       timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    for cid, needle in (("batch", "batch 3 is not a positive multiple of the 2 devices"),
                        ("select", "select batch 3 is not a positive multiple of the 2 devices"),
                        ("bench", "batch 3 is not a positive multiple of the 2 devices")):
        rc, err = got[cid]
        assert rc == 2 and needle in _one_line(err), (cid, rc, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no run folder, no JSON
