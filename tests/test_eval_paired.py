"""eval.paired (esl_mjx.sim.paired): the paired bootstrap against scipy.stats.bootstrap, and its file checks."""

import json

import numpy as np
import pytest
from scipy import stats

from esl_mjx.errors import InvalidConfigError
from esl_mjx.sim import paired
from eval import paired as paired_cli


def test_bootstrap_ci_matches_scipy():
    rng = np.random.default_rng(3)
    base = rng.gamma(2.0, 10.0, 300)
    other = base + rng.normal(-2.0, 8.0, 300)  # paired: the same arms, a shift plus noise
    r = paired.paired_difference(base, other, resamples=40000, seed=1)
    ref = stats.bootstrap((other - base,), np.mean, n_resamples=40000, method="percentile",
                          random_state=np.random.default_rng(2)).confidence_interval
    width = ref.high - ref.low
    assert abs(r["ci"][0] - ref.low) < 0.03 * width and abs(r["ci"][1] - ref.high) < 0.03 * width
    np.testing.assert_allclose(r["diff"], np.mean(other - base), rtol=1e-12)
    # Pairing matters: the unpaired CI (independent resampling of each) is much wider here.
    unpaired = stats.bootstrap((other, base), lambda x, y: np.mean(x) - np.mean(y), n_resamples=4000,
                               method="percentile", random_state=np.random.default_rng(4)).confidence_interval
    assert (unpaired.high - unpaired.low) > 1.5 * width


def _write(path, base, other, diverged=0):
    level = lambda f, d: dict(frechet=list(f), frechet_seed_means=[float(np.mean(f))], diverged_arms=d)
    path.write_text(json.dumps({"results": {"A": {"0.01": level(base, 0)}, "B": {"0.01": level(other, diverged)}}}))
    return path


def _write_legacy(path):
    level = dict(frechet_mean=1.0, frechet_seed_means=[1.0], diverged_arms=0)
    path.write_text(json.dumps({"results": {"A": {"0.01": level}, "B": {"0.01": level}}}))
    return path


def test_files_are_concatenated_and_checked(tmp_path, capsys):
    f1 = _write(tmp_path / "a.json", [1.0, 2.0], [0.5, 1.0])
    f2 = _write(tmp_path / "b.json", [3.0], [2.0])
    a, b, sa, sb = paired.load_pairs([f1, f2], "A", "B", "0.01")
    assert a.tolist() == [1.0, 2.0, 3.0] and b.tolist() == [0.5, 1.0, 2.0] and sa == [[1.5], [3.0]]
    assert paired_cli.main([str(f1), str(f2), "--base", "A", "--other", "B"]) == 0
    assert "-0.83" in capsys.readouterr().out  # mean of (-0.5, -1, -1)
    with pytest.raises(InvalidConfigError, match="no model 'C'"):
        paired.load_pairs([f1], "A", "C", "0.01")
    with pytest.raises(InvalidConfigError, match="do not pair"):
        paired.load_pairs([_write(tmp_path / "c.json", [1.0, 2.0], [1.0], diverged=1)], "A", "B", "0.01")
    with pytest.raises(InvalidConfigError, match="older eval.sim"):  # no per-arm scores kept
        paired.load_pairs([_write_legacy(tmp_path / "d.json")], "A", "B", "0.01")
    with pytest.raises(InvalidConfigError, match="equal non-empty"):
        paired.paired_difference([1.0, 2.0], [1.0])
    assert paired_cli.main([str(tmp_path / "missing.json"), "--base", "A", "--other", "B"]) == 2
