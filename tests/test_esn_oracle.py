"""The ESN against ReservoirPy 0.4.2 as an oracle, on one shared reservoir: the same W, W_in and leak
given to ReservoirPy's ``Reservoir`` (float64 NumPy) and its ``Ridge``. Teacher-forced states, then the
fitted readouts' predictions on the windows they were fitted on and on windows of other demos.

Ours regularises the bias column of the ridge, ReservoirPy centres the data and leaves the bias free;
with more rows than nodes the difference stays far below the tolerance (measured: states 1.4e-7,
predictions 5e-6 to 9e-6 at λ 1e-6 and 1e-2)."""

import numpy as np
import pytest

import jax.numpy as jnp
from reservoirpy.nodes import Reservoir, Ridge

from esl_mjx.data import lasa
from esl_mjx.data.windows import fit_normaliser, make_windows, normalise
from esl_mjx.models.esn import build_esn, harvest_states, ridge
from esl_mjx.models.reservoir import build_reservoir, ell_to_dense

LEAK = 0.3


@pytest.fixture(scope="module")
def windows():
    pos = np.concatenate([s.pos for s in lasa.load_all(lasa.SHAPES[:4])]).astype(np.float32)  # 28 demos
    w = make_windows(normalise(jnp.asarray(pos), fit_normaliser(pos)))
    return np.asarray(w.inputs), np.asarray(w.targets).reshape(*w.targets.shape[:2], -1)  # (28, 20, 2), (28, 20, 96)


def _theirs(res, inputs):
    r = Reservoir(W=np.asarray(ell_to_dense(res.w), np.float64), Win=np.asarray(res.w_in, np.float64), bias=0.0,
                  lr=LEAK)
    out = []
    for d, u in enumerate(inputs):
        if d:
            r.reset()  # every demo from the zero state, as ours
        out.append(r.run(u.astype(np.float64)))
    return np.stack(out)


@pytest.mark.parametrize("n, lam", [(100, 1e-6), (300, 1e-2)])
def test_states_and_ridge_predictions_equal_reservoirpys(windows, n, lam):
    inputs, targets = windows
    res = build_reservoir(3, n=n, p=0.05, spectral_radius=0.9, leak=LEAK, input_scale=0.5)
    ours = np.asarray(harvest_states(build_esn(res), jnp.asarray(inputs)), np.float64)  # (D, W, N)
    theirs = _theirs(res, inputs)
    np.testing.assert_allclose(ours, theirs, atol=1e-6)
    fit, other = slice(0, 21), slice(21, 28)  # 420 rows fitted; 140 rows of 7 other demos
    w, b = ridge(ours[fit].reshape(-1, n), targets[fit].reshape(-1, targets.shape[-1]), lam)
    readout = Ridge(ridge=lam)
    readout.fit(list(theirs[fit]), list(targets[fit]))
    for part in (fit, other):
        mine = ours[part].reshape(-1, n) @ w + b
        oracle = np.concatenate([readout.run(t) for t in theirs[part]])
        assert np.abs(oracle).max() > 0.5  # a real prediction, in model units
        np.testing.assert_allclose(mine, oracle, atol=1e-4)
