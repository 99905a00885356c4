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
