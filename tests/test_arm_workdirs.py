"""The one-program study's folders: a rerun resumes only the study that made them (studies/arm/e2e_seeds.py)."""

import dataclasses
import json

import pytest

from esl_mjx.errors import WorkdirError
from esl_mjx.learn.config import RunConfig
from esl_mjx.sim.config import SimConfig
from studies.arm.e2e_seeds import prepare_workdirs


def test_a_rerun_with_another_config_or_other_seeds_is_refused_before_any_compute(tmp_path):
    configs = [SimConfig(lr_peak=1e-5, run=RunConfig(seed=s)) for s in (0, 1)]
    wd = prepare_workdirs(configs, tmp_path)
    assert json.loads((wd / "seeds.json").read_text()) == {"seeds": [0, 1]}
    before = {p: p.read_bytes() for p in tmp_path.rglob("*.json")}
    assert len(before) == 3  # each seed's config.json and the program's seeds
    prepare_workdirs(configs, tmp_path)  # the same study resumes
    with pytest.raises(WorkdirError, match="lr_peak: 1e-05 -> 0.0003"):
        prepare_workdirs([dataclasses.replace(c, lr_peak=3e-4) for c in configs], tmp_path)
    with pytest.raises(WorkdirError, match=r"seeds \[0, 1\], not \[1, 0\]"):
        prepare_workdirs(configs[::-1], tmp_path)
    assert {p: p.read_bytes() for p in tmp_path.rglob("*.json")} == before


def test_a_fine_tune_refuses_a_writer_other_than_its_configs_before_writing(tmp_path):
    """``train_seeds`` trains through the writer its configs name (``SimConfig.ik_iterations``, ``.timestep``):
    the reference writer handed to a fast-writer config is refused before any folder is made, and the
    writer ``build_writer`` makes from the config's overrides has them."""
    from esl_mjx.errors import InvalidConfigError
    from esl_mjx.sim.writer import build_writer
    from studies.arm.e2e_seeds import train_seeds

    fast = [SimConfig(ik_iterations=1, timestep=0.005, run=RunConfig(seed=s)) for s in (0, 1)]
    with pytest.raises(InvalidConfigError, match=r"trains with \{'ik_iterations': 2, 'timestep': 0.002\}, the "
                                                 r"configs ask for \{'ik_iterations': 1, 'timestep': 0.005\}"):
        train_seeds(fast, tmp_path, build_writer())
    assert list(tmp_path.iterdir()) == []
    w = build_writer(**fast[0].writer_overrides)
    assert (w.config.ik_iterations, w.config.timestep, w.config.substeps) == (1, 0.005, 2)
