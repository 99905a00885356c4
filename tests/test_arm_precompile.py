"""The arm study's fine-tune compiled ahead (studies.arm.e2e_seeds.precompile) against the same fine-tune
compiled where it starts: the same losses, selection and parameters to the bit, and the step it ran was
the precompiled one (its own jit is never called); a precompiled step of another setup is not used."""

import dataclasses
import json

import jax
import numpy as np
import pytest

from esl_mjx.learn.pipeline import train_and_evaluate
from esl_mjx.learn.run_dir import load_policy
from esl_mjx.sim import seed_stack as ss
from esl_mjx.sim.point_writer import PointWriter
from studies.arm import e2e_seeds
from studies.arm.config import study_config, with_common_width
from train.configs.sim import default_config

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

SEEDS = (0, 2)


@pytest.fixture(scope="module")
def kinematic(tmp_path_factory):
    """Two seeds' tiny held-out kinematic ESLs, padded to one ELL width as the study pads them."""
    root = tmp_path_factory.mktemp("kin")
    cfgs = [study_config("kinematic", "Sshape", s, 0, steps=2) for s in SEEDS]
    cfgs = with_common_width([dataclasses.replace(c, reservoir=dataclasses.replace(c.reservoir, n_nodes=64))
                              for c in cfgs])
    runs = []
    for s, c in zip(SEEDS, cfgs):
        train_and_evaluate(c, root / f"kinematic_{s}", progress=False)
        runs.append(root / f"kinematic_{s}")
    return runs


def _configs(runs, **over):
    kw = dict(mode="end_to_end", batch=2, points=49, segments=True, noise=0.01, lr_peak=1e-3, steps=3, warmup_steps=1,
              select_batch=2, select_every=1, checkpoint_every=10, eval_noise=())
    return [default_config("esl", "Sshape", s, init_run=str(r), **{**kw, **over}) for s, r in zip(SEEDS, runs)]


class _NoJit(ss.SeedPrograms):
    def __init__(self):
        super().__init__()

        def refuse(*a, **k):
            raise AssertionError("the fine-tune compiled its own step")

        self.train_step = self.batch_loss = refuse


def test_a_precompiled_fine_tune_equals_the_one_compiled_where_it_starts(kinematic, tmp_path, monkeypatch):
    writer = PointWriter()
    configs = _configs(kinematic)
    pre = e2e_seeds.precompile(configs, writer, kinematic[0])
    assert list(tmp_path.iterdir()) == []
    ref = e2e_seeds.train_seeds(configs, tmp_path / "ref", writer, log=lambda s: None)
    logs = []
    with monkeypatch.context() as m:
        m.setattr(ss, "SeedPrograms", _NoJit)
        got = e2e_seeds.train_seeds(configs, tmp_path / "ahead", writer, log=logs.append, precompiled=pre)
    assert not [line for line in logs if "compil" in line], logs
    a, b = (json.loads((tmp_path / w / "e2e_program" / "curves.json").read_text()) for w in ("ref", "ahead"))
    assert a == b and len(a["loss"]) == 3 and a["loss"][0][0] != a["loss"][0][1]
    for r, g in zip(ref, got):
        (_, pr, _), (_, pg, _) = load_policy(r), load_policy(g)
        for x, y in zip(jax.tree.leaves(pr), jax.tree.leaves(pg)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_a_precompiled_step_of_another_setup_is_not_used(kinematic, tmp_path):
    writer = PointWriter()
    pre = e2e_seeds.precompile(_configs(kinematic, lr_peak=5e-4), writer, kinematic[0])
    logs = []
    e2e_seeds.train_seeds(_configs(kinematic), tmp_path, writer, log=logs.append, precompiled=pre)
    assert "end to end: the precompiled step is for another setup; compiling it" in logs
    ref = e2e_seeds.train_seeds(_configs(kinematic), tmp_path / "ref", writer, log=lambda s: None)
    a, b = (json.loads((w / "e2e_program" / "curves.json").read_text()) for w in (tmp_path, tmp_path / "ref"))
    assert a == b  # the lr 1e-3 step it compiled, not the lr 5e-4 one
