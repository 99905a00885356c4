"""RunConfig in parts: a config.json of the flat layout (before the parts) still reads, each old key
landing in its part; to_dict -> from_dict round-trips; an unknown key is refused, naming it. The same
for the configs that hold a RunConfig under "run" (MultiTaskConfig, SimConfig)."""

import dataclasses
import json
import pathlib

import pytest

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import FLAT_KEYS, PARTS, ReadoutConfig, RunConfig
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.sim.config import SimConfig

# A config.json written by train.sweep before the parts (docs/data/worst_folds/esl_cv_C_f3_s2): flat, and
# older still than the fields objective, inner_loss, soft_dtw_gamma, bptt_selection, mixup, start_transplants.
OLD = json.loads((pathlib.Path(__file__).parent / "data" / "old_run_config.json").read_text())


def test_an_old_flat_config_lands_in_its_parts():
    cfg = RunConfig.from_dict(OLD)
    assert (cfg.model, cfg.shape, cfg.seed, cfg.protocol, cfg.fold, cfg.hidden) == ("esl", "CShape", 2, "heldout", 3, 48)
    assert (cfg.reservoir.n_nodes, cfg.reservoir.spectral_radius, cfg.reservoir.leak, cfg.reservoir.input_scale,
            cfg.reservoir.topology, cfg.reservoir.weight_range) == (5000, 0.95, 0.75, 2.0, "bernoulli", (-0.5, 0.5))
    assert (cfg.optimiser.steps, cfg.optimiser.lr_peak, cfg.optimiser.decay_steps, cfg.optimiser.module_lr) == (
        0, 1e-8, 190, ())
    assert (cfg.bptt.feedback, cfg.bptt.objective, cfg.bptt.selection) == ("rollout", "demos", "final")  # the
    # last two: defaults of fields the old file predates
    assert (cfg.data.window_stride, cfg.data.n_windows, cfg.data.input_noise, cfg.data.noise_from_window) == (
        48, 21, 0.02, 1)
    assert cfg.readout == ReadoutConfig(kind="linear+mlp", warm_start=True, ridge=1e-3,
                                        warm_ridges=(0.1, 1.0, 10.0, 100.0, 1000.0), ridge_selection="inner_folds")
    assert (cfg.evaluation.noise_scales, cfg.evaluation.latency_repeats, cfg.evaluation.start_radii) == (
        (0.0, 0.5, 1.0, 2.0, 4.0), 50, (2.0, 5.0))
    # every old key has moved: the nested dict holds each old value at its new place
    nested = cfg.to_dict()
    for key, value in OLD.items():
        place = FLAT_KEYS.get(key)
        got = nested[place[0]][place[1]] if place else nested[key]
        assert json.loads(json.dumps(got)) == value, key


def test_round_trip_and_the_nested_layout_on_disk():
    cfg = RunConfig.from_dict(OLD)
    d = json.loads(json.dumps(cfg.to_dict()))  # as config.json holds it
    assert set(d) == {f.name for f in dataclasses.fields(RunConfig)} and set(PARTS) <= set(d)
    assert "n_nodes" not in d and d["reservoir"]["n_nodes"] == 5000 and d["readout"]["kind"] == "linear+mlp"
    assert RunConfig.from_dict(d) == cfg
    fresh = RunConfig()
    assert RunConfig.from_dict(json.loads(json.dumps(fresh.to_dict()))) == fresh


def test_unknown_keys_are_refused_by_name():
    with pytest.raises(InvalidConfigError, match=r"unknown config keys \['bogus'\]"):
        RunConfig.from_dict({**OLD, "bogus": 1})
    with pytest.raises(InvalidConfigError, match=r"unknown config keys \['optimiser.lr'\]"):
        RunConfig.from_dict({"optimiser": {"lr": 1e-3}})
    with pytest.raises(InvalidConfigError, match="steps' given twice"):
        RunConfig.from_dict({"steps": 3, "optimiser": {"steps": 4}})


def test_configs_holding_an_old_flat_run_read_it():
    run = RunConfig.from_dict(OLD)
    multi = MultiTaskConfig.from_dict({"shapes": ["CShape"], "run": OLD})
    assert multi.run == run
    sim = SimConfig.from_dict({"mode": "kinematic", "run": OLD})
    assert sim.run == run and SimConfig.from_dict(json.loads(json.dumps(sim.to_dict()))) == sim
    with pytest.raises(InvalidConfigError, match="bogus"):
        SimConfig.from_dict({"run": {**OLD, "bogus": 1}})
