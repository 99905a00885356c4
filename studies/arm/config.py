"""Configs as code for the arm study (``python -m studies.arm train``): the LASA runs of its labels.

``kinematic`` is the ``esl_cv`` variant by default (``train/configs/variants.py``: the ridge ESL, λ chosen by
inner folds, no BPTT step: the ESL that generalises held out), or the ESL variant named by ``kinematic``
(the default ``esl``, which also comes back after a push, once a GPU round registers it:
docs/results/sim.md); ``ff`` and ``ff_ens`` each model's ``train/configs/<model>.py`` default; each with one
demo held out (``protocol="heldout"``, ``fold``) and the light LASA evaluation of ``train.sweep
--light-eval`` without the pushes (the study scores every policy on the arm, not on LASA). The
``noise_control`` config derives from the kinematic run's (:func:`studies.arm.noise_match.control_config`);
``end_to_end`` is ``train.sim``'s.

>>> c = study_config("ff_ens", "Sshape", 3, 0, steps=2)
>>> c.model, c.seed, c.protocol, c.fold, c.optimiser.steps, c.evaluation.noise_scales, c.evaluation.push_radii
('ff_ens', 3, 'heldout', 0, 2, (0.0,), ())
>>> k = study_config("kinematic", "Sshape", 3, 0, steps=2)
>>> k.model, k.optimiser.steps, k.readout.ridge_selection
('esl', 0, 'inner_folds')
>>> d = study_config("kinematic", "Sshape", 3, 0, kinematic="esl")
>>> d.readout.ridge_rule, d.readout.warm_noises, d.data.n_windows
('recovery', (0.1, 0.2), 42)
>>> study_config("kinematic", "Sshape", 3, 0, kinematic="ff")
Traceback (most recent call last):
...
esl_mjx.errors.InvalidConfigError: kinematic 'ff': not an ESL variant of train/configs/variants.py
"""

from __future__ import annotations

import dataclasses

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.config import RunConfig
from train.configs import get_config
from train.configs.variants import VARIANTS, variant

__all__ = ["LASA_LABELS", "LIGHT_EVAL", "study_config", "with_common_width"]

LASA_LABELS = {"kinematic": "esl_cv", "ff": "ff", "ff_ens": "ff_ens"}  # label -> config (model or variant)
LIGHT_EVAL = dict(noise_scales=(0.0,), noise_repeats=1, latency_repeats=1,  # as train.sweep --light-eval,
                  push_radii=())  # and no LASA push: its 48 pushed drawings per run are not in the study


def study_config(label: str, shape: str, seed: int, fold: int, steps: int | None = None,
                 kinematic: str = LASA_LABELS["kinematic"]) -> RunConfig:
    """The :class:`RunConfig` of a LASA-trained label of the study (``steps``: override of a BPTT recipe's
    steps, e.g. a dry run's; ``kinematic``: the ESL variant the ``kinematic`` label trains)."""
    if label not in LASA_LABELS:
        raise InvalidConfigError(f"label {label!r} is not trained on LASA alone; those are {', '.join(LASA_LABELS)}")
    name = LASA_LABELS[label]
    if label == "kinematic":
        if kinematic not in VARIANTS or variant(kinematic, shape, seed).model != "esl":
            raise InvalidConfigError(f"kinematic {kinematic!r}: not an ESL variant of train/configs/variants.py")
        name = kinematic
    run = variant(name, shape, seed) if name in VARIANTS else get_config(name, shape, seed)
    run = dataclasses.replace(run, protocol="heldout", fold=fold,
                              evaluation=dataclasses.replace(run.evaluation, **LIGHT_EVAL))
    if steps is not None and run.optimiser.steps > 0:  # a ridge recipe stays one
        warm = min(run.optimiser.warmup_steps, steps)  # a dry run's few steps: the cosine still decays over them
        run = dataclasses.replace(run, optimiser=dataclasses.replace(run.optimiser, steps=steps, warmup_steps=warm,
                                                                     decay_steps=max(steps - warm, 1)))
    return run


def with_common_width(cfgs: list[RunConfig]) -> list[RunConfig]:
    """``cfgs`` (one per seed) with every reservoir padded to the widest ELL layout among their seeds
    (``ReservoirConfig.ell_width``), so the seeds share their compiled programs; models without a
    reservoir unchanged.

    >>> cs = with_common_width([study_config(label, "Sshape", s, 0) for label, s in (("kinematic", 1),
    ...                         ("kinematic", 2), ("ff", 1))])
    >>> [c.reservoir.ell_width for c in cs]  # seed 1's own width is 82, seed 2's 80
    [82, 82, 0]
    """
    from esl_mjx.models.reservoir import ell_width

    with_res = [c for c in cfgs if c.model in ("esl", "esn")]
    if not with_res:
        return list(cfgs)
    width = max(ell_width(c.seed, c.reservoir.n_nodes, c.reservoir.connectivity, c.reservoir.weight_range,
                          c.reservoir.topology) for c in with_res)
    return [dataclasses.replace(c, reservoir=dataclasses.replace(c.reservoir, ell_width=width))
            if c.model in ("esl", "esn") else c for c in cfgs]
