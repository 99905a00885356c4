"""The registered settings and recipes of docs/recovery.md, and the inner-fold rule J.

A *setting* is one training set-up of the ridge readout (windows, input noise of the 8 noisy copies,
corrective pushed copies); a *recipe* is a set of settings and the rule that picks one setting and one
λ per outer fold from their inner-fold scores.
"""

from __future__ import annotations

import dataclasses

from esl_mjx.learn.ridge_selection import RECOVERY, recovery_score

__all__ = ["LAMBDAS", "NOISE_COPIES", "COPIES", "PUSH_WINDOWS", "R_EVAL", "AFTER", "N_ANGLES", "RHO_BAR", "KAPPA",
           "Setting", "SETTINGS", "RECIPES", "rule_j", "choose"]

LAMBDAS = (0.1, 1.0, 10.0, 100.0, 1000.0)  # esl_cv's grid
NOISE_COPIES = 8  # as the pipeline's ridge fits (esl_mjx.learn.config.NOISE_COPIES)
COPIES, PUSH_WINDOWS = 32, 20  # corrective copies per training demo, pushed at windows 1..20 in turn
# the pushes scored (LASA units, after queries 5 and 10, directions) and J = F + KAPPA max(0, max_q rho_q - RHO_BAR):
# the library's rule (esl_mjx.learn.ridge_selection.RECOVERY), which the pipeline's variants use too
R_EVAL, AFTER, N_ANGLES = RECOVERY["radius"], RECOVERY["after"], RECOVERY["n_angles"]
RHO_BAR, KAPPA = RECOVERY["bar"], RECOVERY["kappa"]


@dataclasses.dataclass(frozen=True)
class Setting:
    """One training set-up: ``n_windows`` windows per demo, the noisy copies at std ``noise`` (model
    units), and with ``push_radius`` > 0 (LASA units) 32 corrective copies of half-life ``half_life`` points;
    with ``extra_noise`` > 0, 8 more noisy copies at that std (clean targets)."""

    name: str
    n_windows: int = 42
    noise: float = 0.02
    push_radius: float = 0.0
    half_life: float = 0.0
    extra_noise: float = 0.0  # > 0: 8 more noisy copies at this std beside those at ``noise``


PLAIN21 = Setting("plain21", n_windows=21)
PLAIN42 = Setting("plain42")
CORR = tuple(Setting(f"corr_r{r:g}_h{h:g}", push_radius=r, half_life=h) for r in (2.5, 5.0, 10.0) for h in (48, 96, 192))
DART = tuple(Setting(f"dart_s{s:g}", noise=s) for s in (0.05, 0.1, 0.2))
# Round 2 (registered after round 1's held-out numbers on S, C, L; docs/recovery.md): the DART copies
# beside the 0.02 ones instead of in their place.
DART_MIX = tuple(Setting(f"dart_mix_s{s:g}", extra_noise=s) for s in (0.1, 0.2))
SETTINGS = {s.name: s for s in (PLAIN21, PLAIN42, *CORR, *DART, *DART_MIX)}

# name: (settings in tie-break order, rule); "frechet": the lowest mean inner Fréchet (esl_cv's own rule)
RECIPES = {
    "esl_cv": (("plain21",), "frechet"),
    "esl_cv_stop": (("plain42",), "frechet"),
    "corr": (("corr_r5_h96",), "J"),
    "corr_joint": (tuple(s.name for s in CORR), "J"),
    "dart": (tuple(s.name for s in DART), "J"),
    "recover": (("plain42", *(s.name for s in CORR), *(s.name for s in DART)), "J"),
    "dart_mix": (tuple(s.name for s in DART_MIX), "J"),
    "recover_mix": (("plain42", *(s.name for s in CORR), *(s.name for s in DART), *(s.name for s in DART_MIX)), "J"),
}


def rule_j(frechet_mean: float, rho_q5: float, rho_q10: float) -> float:
    """``J = F + 10 · max(0, max(ρ_5, ρ_10) − 0.2)`` (docs/recovery.md).

    >>> rule_j(3.0, 0.1, 0.15), round(rule_j(3.0, 0.5, 0.3), 9)
    (3.0, 6.0)
    """
    return recovery_score(frechet_mean, {5: rho_q5, 10: rho_q10})


def choose(inner: dict, settings, rule: str) -> tuple[str, float, float]:
    """``(setting, λ, score)`` among ``settings`` × :data:`LAMBDAS` from ``inner[setting][str(λ)] =
    {"frechet_mean", "rho_tail_q5", "rho_tail_q10"}`` (inner-fold scores): the lowest score by ``rule``
    ("J": :func:`rule_j`; "frechet": the mean inner Fréchet alone), ties to the first in (setting order,
    λ ascending).

    >>> row = lambda f, r: {str(lam): {"frechet_mean": f, "rho_tail_q5": r, "rho_tail_q10": r} for lam in LAMBDAS}
    >>> inner = {"a": row(2.0, 1.0), "b": row(3.0, 0.1)}
    >>> choose(inner, ("a", "b"), "J"), choose(inner, ("a", "b"), "frechet")
    (('b', 0.1, 3.0), ('a', 0.1, 2.0))
    """
    best = None
    for s in settings:
        for lam in LAMBDAS:
            r = inner[s][str(lam)]
            score = r["frechet_mean"] if rule == "frechet" else rule_j(r["frechet_mean"], r["rho_tail_q5"], r["rho_tail_q10"])
            if best is None or score < best[2] - 1e-9:
                best = (s, lam, float(score))
    return best
