"""Table 1's latency from a committed sweep summary: ``python -m eval.protocols --metric latency_ms``.

The reference is a hand computation on a tiny summary: three seeds of one ESL run on S with
latencies 10, 12 and 17 ms have mean 13, sample std sqrt(((10-13)^2 + (12-13)^2 + (17-13)^2) / 2)
= sqrt(13) = 3.6056, and 95% interval 13 -/+ t_{0.975, 2} sqrt(13) / sqrt(3) = 13 -/+ 4.3027 *
2.0817 = [4.04, 21.96]; the paper's latency beside it is Table 1's 3.75 ms (its Fréchet 2.385).
"""

import json

from eval.protocols import main


def _summary(tmp_path):
    runs = {f"esl/Sshape/train_seed{s}": {"frechet_mean": 1.0 + s, "latency_ms": ms,
                                           "convergence": {"final_distance_mean": 5.0}}
            for s, ms in enumerate((10.0, 12.0, 17.0))}
    p = tmp_path / "summary.json"
    p.write_text(json.dumps(runs))
    return str(p)


def _esl_row(capsys, argv):
    main(argv)
    return next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| esl |"))


def test_latency_column_against_a_hand_computation(tmp_path, capsys):
    row = _esl_row(capsys, ["--metric", "latency_ms", "--shapes", "S", _summary(tmp_path)])
    assert row == "| esl | - | - | 13.00 ± 3.61 [4.04, 21.96] (paper 3.75) |"


def test_paper_value_follows_the_metric(tmp_path, capsys):
    s = _summary(tmp_path)
    # Fréchet 1, 2, 3: mean 2, std 1, 2 -/+ 4.3027 / sqrt(3) = [-0.48, 4.48]; the paper's Fréchet beside it
    assert _esl_row(capsys, ["--shapes", "S", s]) == "| esl | - | - | 2.00 ± 1.00 [-0.48, 4.48] (paper 2.385) |"
    # a metric the paper does not report gets no paper value
    assert _esl_row(capsys, ["--metric", "final_distance", "--shapes", "S", s]) == \
        "| esl | - | - | 5.00 ± 0.00 [5.00, 5.00] |"
