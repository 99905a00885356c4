"""The run directory: which pipeline wrote a folder, its typed readers, and each pipeline's workdir rule."""

import dataclasses
import json

import pytest

from esl_mjx.errors import ArchitectureMismatchError, CheckpointMissingError, RunFileError, WorkdirError
from esl_mjx.learn import run_dir as learn_run_dir
from esl_mjx.learn.config import OptimiserConfig, RunConfig
from esl_mjx.multitask import run_dir as multitask_run_dir
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.run import run_dir
from esl_mjx.sim import run_dir as sim_run_dir
from esl_mjx.sim.config import SimConfig

TINY = RunConfig(model="ff", shape="Sshape", optimiser=OptimiserConfig(steps=4))
MULTI = MultiTaskConfig(shapes=("S", "C"), run=TINY, heldout=False)
# The flat multi-task config.json of older runs (the run's values beside the multi-task ones).
FLAT_MULTI = {"model": "ff", "shapes": ["Sshape", "CShape"], "seed": 0, "steps": 4, "heldout": False}


def _written(path, d):
    path.mkdir(parents=True, exist_ok=True)
    (path / run_dir.CONFIG).write_text(json.dumps(d))
    return path


def test_pipeline_of_every_layout(tmp_path):
    lasa = learn_run_dir.prepare_run_dir(tmp_path / "lasa", TINY)
    multi = multitask_run_dir.prepare_run_dir(tmp_path / "multi", MULTI)
    sim = sim_run_dir.prepare_run_dir(tmp_path / "sim", SimConfig(run=TINY))
    old_multi = _written(tmp_path / "old_multi", FLAT_MULTI)
    old_sim = _written(tmp_path / "old_sim", {"model": "ff", "steps": 4})  # the policy's flat config, the sim's
    # knobs beside it
    (old_sim / run_dir.LEGACY_SIM_CONFIG).write_text(json.dumps({"model": "ff", "mode": "end_to_end"}))
    got = {p.name: run_dir.pipeline_of(p) for p in (lasa, multi, sim, old_multi, old_sim)}
    assert got == {"lasa": "lasa", "multi": "multitask", "sim": "sim", "old_multi": "multitask", "old_sim": "sim"}
    assert set(got.values()) == set(run_dir.PIPELINES)
    assert [run_dir.nests_run(p) for p in (lasa, multi, sim, old_multi, old_sim)] == [False, True, True, False, False]
    assert multitask_run_dir.read_config(old_multi) == MultiTaskConfig.from_dict(FLAT_MULTI)
    assert multitask_run_dir.read_config(multi) == MULTI and learn_run_dir.read_config(lasa) == TINY


def test_a_folder_without_or_with_a_damaged_config_is_named(tmp_path):
    with pytest.raises(CheckpointMissingError, match="no config.json in run directory '.*empty'"):
        run_dir.pipeline_of(tmp_path / "empty")
    cut = _written(tmp_path / "cut", {})
    (cut / run_dir.CONFIG).write_text('{"model": "f')
    with pytest.raises(RunFileError, match="cut/config.json is not valid JSON"):
        run_dir.pipeline_of(cut)
    with pytest.raises(RunFileError, match="cut/config.json is not valid JSON"):
        run_dir.nests_run(cut)
    with pytest.raises(RunFileError, match="does not hold a MultiTaskConfig"):
        multitask_run_dir.read_config(_written(tmp_path / "lasa", TINY.to_dict()))


def test_has_checkpoint_needs_a_finished_step(tmp_path):
    assert not run_dir.has_checkpoint(tmp_path / "none")
    (tmp_path / "c" / "tmp.orbax-checkpoint-tmp-1").mkdir(parents=True)  # an unfinished save
    assert not run_dir.has_checkpoint(tmp_path / "c")
    (tmp_path / "c" / "3").mkdir()
    assert run_dir.has_checkpoint(tmp_path / "c") and not (tmp_path / "none").exists()


def test_load_policy_refuses_a_multitask_run_by_name(tmp_path):
    multi = multitask_run_dir.prepare_run_dir(tmp_path / "multi", MULTI)
    with pytest.raises(ArchitectureMismatchError, match="'.*multi' holds a multi-task run"):
        learn_run_dir.load_policy(multi)
    assert sorted(p.name for p in multi.iterdir()) == [run_dir.CONFIG]  # nothing written


def _longer(run: RunConfig) -> RunConfig:
    return dataclasses.replace(run, optimiser=dataclasses.replace(run.optimiser, steps=9))


@pytest.mark.parametrize("module, cfg, free, fixed, named", [
    (learn_run_dir, TINY, _longer, lambda c: dataclasses.replace(c, seed=1), "seed"),
    (learn_run_dir, TINY, _longer, lambda c: dataclasses.replace(c, optimiser=OptimiserConfig(lr_peak=0.1)),
     "optimiser.lr_peak"),
    (multitask_run_dir, MULTI, lambda c: dataclasses.replace(c, heldout=True, run=_longer(c.run)),
     lambda c: dataclasses.replace(c, d_model=32), "d_model"),
    (sim_run_dir, SimConfig(run=TINY), lambda c: dataclasses.replace(c, steps=9, run=_longer(c.run)),
     lambda c: dataclasses.replace(c, batch=8), "batch"),
])  # fmt: skip
def test_each_pipeline_prepares_its_run_dir_with_its_free_fields(tmp_path, module, cfg, free, fixed, named):
    wd = module.prepare_run_dir(tmp_path / "wd", cfg)
    assert wd.is_absolute()
    module.prepare_run_dir(wd, free(cfg))
    with pytest.raises(WorkdirError, match=f"{named}: "):
        module.prepare_run_dir(wd, fixed(cfg))
