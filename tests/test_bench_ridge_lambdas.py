"""bench.ridge_lambdas: the two ways of fitting a λ grid agree (the eigendecomposition against one
Cholesky per λ, and both against NumPy's direct solve), and the quick run prints both systems."""

import numpy as np

from bench.records import markdown_tables
from bench.ridge_lambdas import _states, cholesky_path, main
from esl_mjx.models.esn import spectral_ridge


def test_both_paths_are_the_direct_solve():
    xa, y = _states(120, 80, 0)  # the primal system: 81 unknowns from 120 rows
    gram, lams = xa.T @ xa, (0.1, 10.0)
    rhs = xa.T @ y
    direct = np.stack([np.linalg.solve(gram + lam * np.eye(gram.shape[0]), rhs) for lam in lams])
    np.testing.assert_allclose(cholesky_path(gram, rhs, lams), direct, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(spectral_ridge(gram, rhs, lams), direct, rtol=1e-6, atol=1e-8)


def test_quick_run_prints_a_dual_and_a_primal_row(capsys):
    assert main(["--quick"]) == 0
    (table,) = markdown_tables(capsys.readouterr().out)
    rows = {r[0]: r for r in table["rows"]}
    assert [rows["600"][1], rows["1500"][1]] == ["dual", "primal"]
    assert [rows["600"][2], rows["1500"][2]] == ["600", "1001"]
    assert all(float(r[-1]) < 1e-6 for r in table["rows"])  # the two fits are the same fit
