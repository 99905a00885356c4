"""Corrective pushed copies (esl_mjx.learn.corrective) against a point-by-point Python loop and the
closed form of the push plan; bad input is a typed error naming the value."""

import numpy as np
import pytest

from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn import corrective


def loop_path(demo, t0, delta, half_life, n_points):
    """p(t) = d(min(t, T − 1)) + [t ≥ t0] δ 2^(−(t − t0)/h), one point at a time."""
    out = np.zeros((n_points, demo.shape[1]))
    for t in range(n_points):
        out[t] = demo[min(t, demo.shape[0] - 1)]
        if t >= t0:
            out[t] += delta * 2.0 ** (-(t - t0) / half_life)
    return out


def test_push_plan_is_the_golden_angle_cycle():
    windows, offsets = corrective.push_plan(7, 3, 2.5)
    assert windows.tolist() == [1, 2, 3, 1, 2, 3, 1]
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=1), 2.5, rtol=1e-12)
    g = (np.sqrt(5) - 1) / 2
    for k in range(7):
        phi = 2 * np.pi * ((k * g) % 1.0)
        np.testing.assert_allclose(offsets[k], 2.5 * np.array([np.cos(phi), np.sin(phi)]), atol=1e-12)


def test_corrective_windows_match_a_point_by_point_loop():
    rng = np.random.default_rng(0)
    demos = rng.normal(size=(2, 100, 2))
    windows, offsets = np.array([1, 3]), np.array([[0.3, -0.2], [-1.0, 0.5]])
    h, n_windows, window, stride = 20.0, 4, 49, 48  # 4 windows need 193 points: the demos are held at the end
    w, mask = corrective.corrective_windows(demos, windows, offsets, h, n_windows, window, stride)
    assert w.inputs.shape == (4, 4, 2) and w.targets.shape == (4, 4, 48, 2) and mask.shape == (4, 4)
    for i in range(2):
        for k in range(2):
            p = loop_path(demos[i], windows[k] * stride, offsets[k], h, (n_windows - 1) * stride + window)
            c = i * 2 + k
            for j in range(n_windows):
                np.testing.assert_allclose(w.inputs[c, j], p[j * stride], rtol=1e-6, atol=1e-6)
                np.testing.assert_allclose(w.targets[c, j], p[j * stride + 1: j * stride + window], rtol=1e-6, atol=1e-6)
                assert mask[c, j] == (j >= windows[k])
    # window i0's input is the displaced demo point, its first target decays by one point's β
    c = 1  # demo 0, push k = 1 at window 3
    np.testing.assert_allclose(w.inputs[c, 3], demos[0, 99] + offsets[1], rtol=1e-6)
    np.testing.assert_allclose(w.targets[c, 3, 0], demos[0, 99] + offsets[1] * 2 ** (-1 / h), rtol=1e-6)


def test_decaying_push_leaves_the_path_before_t0_alone():
    path = np.arange(12.0).reshape(6, 2)
    out = corrective.decaying_push(path, 4, np.array([1.0, 2.0]), 2.0)
    np.testing.assert_array_equal(out[:4], path[:4])
    np.testing.assert_allclose(out[4:] - path[4:], [[1.0, 2.0], [2 ** -0.5, 2 * 2 ** -0.5]])


@pytest.mark.parametrize("call, name", [
    (lambda: corrective.push_plan(0, 3, 1.0), "copies=0"),
    (lambda: corrective.push_plan(4, 3, 0.0), "radius=0.0"),
    (lambda: corrective.decaying_push(np.zeros((3, 2)), 0, np.ones(2), 0.0), "half-life=0.0"),
    (lambda: corrective.corrective_paths(np.zeros((1, 10, 2)), np.array([5]), np.ones((1, 2)), 4.0, 10, stride=2),
     "windows 5..5"),
])
def test_bad_input_names_the_value(call, name):
    with pytest.raises(InvalidConfigError, match=name.replace(".", r"\.")):
        call()
