"""The default ``esl`` is the recovery study's ``dart_mix``; the variants keep the earlier default as their base."""

import dataclasses

from train.configs import get_config
from train.configs.esl import warm_bptt_config
from train.configs.variants import VARIANTS, variant


def test_default_esl_is_dart_mix_and_the_earlier_default_a_variant():
    new, old = get_config("esl", "CShape", 2), warm_bptt_config("CShape", 2)
    assert new == variant("esl_dart_mix", "CShape", 2) and old == variant("esl_warm_bptt", "CShape", 2)
    r = new.readout
    assert (r.ridge_rule, r.warm_noise_field, r.warm_noises, r.ridge_selection) == (
        "recovery", "extra_noise", (0.1, 0.2), "inner_folds")
    assert (new.optimiser.steps, new.data.n_windows, new.data.input_noise) == (0, 42, 0.02)
    assert (old.optimiser.steps, old.readout.ridge, old.readout.warm_ridges, old.data.n_windows) == (200, 1e-3, (), 21)
    # everything else is the earlier default's: the same reservoir, model and evaluation
    assert dataclasses.replace(new, readout=old.readout, optimiser=old.optimiser, data=old.data) == old


def test_the_esl_variants_change_the_earlier_default_only_where_they_say():
    for name in ("esl_cv", "esl_cv_stop", "esl_dart", "esl_vp"):
        cfg, old = variant(name, "Sshape", 0), warm_bptt_config("Sshape", 0)
        assert cfg.reservoir == old.reservoir and cfg.readout.kind == old.readout.kind == "linear+mlp"
        assert cfg.readout.ridge_rule == ("recovery" if name == "esl_dart" else old.readout.ridge_rule)
    assert variant("paper", "Sshape", 0).readout.warm_start is False and "paper" in VARIANTS  # Alg. 1, App. C
