"""bench.control_step: its records and its HLO counter (bench.hlo); its scanned program against a loop of single
steps is tests/test_control_step_scan.py (a file of its own: the two workers of scripts/test.sh share the compiles)."""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import pytest

from bench.control_step import FIELDS, main
from bench.hlo import hlo_executed, hlo_size

pytestmark = pytest.mark.compile_bound  # scripts/test.sh runs it with XLA's CPU backend at -O0

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _reference_size(compiled) -> dict:
    """Instructions and fusions counted on XLA's own module objects, not on the text."""
    comps = compiled.runtime_executable().hlo_modules()[0].computations()
    ops = [str(i.opcode) for c in comps for i in c.instructions()]
    return {"instructions": len(ops), "fusions": sum(o.endswith("kFusion") for o in ops)}


def test_hlo_size_of_hand_made_programs():
    x = jnp.ones(8)
    chain = jax.jit(lambda x: jnp.sin(x) * 2 + 1).lower(x).compile()  # elementwise: one loop fusion
    sort = jax.jit(jnp.sort).lower(x).compile()  # a sort fuses with nothing
    both = jax.jit(lambda x: jnp.sort(jnp.sin(x) * 2 + 1) * 3 - 1).lower(x).compile()  # a fusion each side
    sizes = [hlo_size(c.as_text()) for c in (chain, sort, both)]
    assert [s["fusions"] for s in sizes] == [1, 0, 2]
    assert sizes == [_reference_size(c) for c in (chain, sort, both)]
    assert sizes[2]["instructions"] > sizes[1]["instructions"] > sizes[0]["instructions"] > 3


def test_hlo_executed_weights_loop_bodies_by_their_trip_counts():
    """A loop of n trips (a sine fusion and a sort each) runs n times its body: 5 and 10 trips differ by 5
    bodies, the kernels outside the loop the same; a conditional runs its larger branch; a scatter that
    XLA's CPU backend expands into a loop counts as one scatter kernel, not as iterations."""
    def program(n):
        loop = lambda x: jax.lax.fori_loop(0, n, lambda i, x: jnp.sort(jnp.sin(x) * 2 + i), x)
        return hlo_executed(jax.jit(loop).lower(jnp.ones(8)).compile().as_text())

    a, b = program(5), program(10)
    assert (a["iterations"], b["iterations"], a["unknown_trips"]) == (5, 10, 0)
    body = (b["kernels"] - a["kernels"]) / 5
    assert body >= 2 and a["kernels"] - 5 * body == b["kernels"] - 10 * body >= 0
    # a conditional runs its larger branch: each order of the two branches counts as that branch run alone,
    # plus what a conditional of two small branches adds to a small one (the predicate)
    def kernels(f):
        return hlo_executed(jax.jit(f).lower(jnp.ones(8)).compile().as_text())["kernels"]

    big, small = (lambda x: jnp.sort(jnp.sin(jnp.sort(jnp.cos(x))))), (lambda x: x * 2)
    both = [kernels(lambda x, f=f, g=g: jax.lax.cond(x[0] > 0, f, g, x)) for f, g in ((big, small), (small, big), (small, small))]
    assert both[0] == both[1] == kernels(big) + both[2] - kernels(small) > both[2]
    scatter = jax.jit(lambda x, i: x.at[i].add(1.0)).lower(jnp.ones(8), jnp.array([1, 3, 3])).compile().as_text()
    s = hlo_executed(scatter)
    assert s["iterations"] == 0 and s["by_scope"].get(("scatter", "fwd", ""), 0) == 1


def _quick(out, *more):
    env = dict(os.environ, PYTHONPATH=ROOT)
    env.pop("OUT", None)
    r = subprocess.run([sys.executable, "-m", "bench.control_step", "--quick", "--out", str(out), *more], cwd=ROOT,
                       env=env, capture_output=True, text=True, timeout=3000)
    assert r.returncode == 0, r.stderr[-3000:]
    recs = [json.loads(line) for line in (out / "control_step.jsonl").read_text().splitlines()]
    for x in recs:
        assert set(FIELDS) <= set(x) and "error" not in x
        assert x["scan"] == 3 and x["repeats"] == 1
        assert x["ms_per_step"] == pytest.approx(1e3 * x["time_s"] / 3)
        assert x["arm_steps_per_s"] == pytest.approx(x["batch"] * 3 / x["time_s"])
        assert x["hlo_fusions"] > 0 and x["hlo_instructions"] > x["hlo_fusions"] and x["compile_s"] > 0
    return recs, r.stdout


def test_quick_writes_one_record_per_measurement(tmp_path):
    """One batch (two MJX compiles, minutes on a CPU); the whole ``--quick`` grid is the slow twin."""
    recs, stdout = _quick(tmp_path, "--batch", "2")
    assert [(x["variant"], x["mode"], x["batch"]) for x in recs] == [("default", "fwd", 2), ("default", "grad", 2)]
    assert all((x["substeps"], x["ik_iterations"], x["unroll"], x["remat"]) == (5, 2, False, False) for x in recs)
    assert recs[1]["hlo_instructions"] > recs[0]["hlo_instructions"]  # the backward pass adds to the program
    assert "| default | grad | 2 | 3 | 2 | 5 |" in stdout


@pytest.mark.slow
def test_quick_grid_with_the_variants(tmp_path):
    recs, _ = _quick(tmp_path, "--variants")
    got = [(x["variant"], x["mode"], x["batch"]) for x in recs]
    assert got == [("default", m, b) for b in (2, 4) for m in ("fwd", "grad")] + [
        ("stacked", "fwd", 2), ("stacked", "grad", 2), ("unroll", "fwd", 2), ("unroll", "grad", 2), ("ik1", "fwd", 2), ("ik1", "grad", 2),
        ("dt5ms", "fwd", 2), ("dt5ms", "grad", 2), ("remat", "grad", 2), ("mjx_step", "fwd", 2),
        ("mjx_step", "grad", 2), ("fast", "fwd", 2), ("fast", "grad", 2), ("fast_remat", "grad", 2)]
    by = {(x["variant"], x["mode"]): x for x in recs if x["batch"] == 2}
    assert (by["dt5ms", "fwd"]["substeps"], by["ik1", "fwd"]["ik_iterations"], by["unroll", "fwd"]["unroll"]) == (2, 1, True)
    assert (by["fast", "grad"]["substeps"], by["fast", "grad"]["ik_iterations"], by["fast_remat", "grad"]["remat"]) == (2, 1, True)
    assert by["remat", "grad"]["remat"] and by["remat", "grad"]["hlo_instructions"] != by["default", "grad"]["hlo_instructions"]
    assert all(by["mjx_step", m]["hlo_instructions"] > by["default", m]["hlo_instructions"] for m in ("fwd", "grad"))
    # the substeps recomputed in the backward pass run fewer kernels than stacked for it
    assert by["stacked", "grad"]["hlo_kernels_run"] > by["default", "grad"]["hlo_kernels_run"]


@pytest.mark.parametrize("bad", [["--batch", "0"], ["--scan", "0"], ["--repeats", "0"], ["--batch", "2", "-1"],
                                 ["--variants", "ik1,ik2"], ["--variants", "default"]])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, bad):
    out = tmp_path / "out"
    assert main([*bad, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --") and not out.exists()


def test_docstring_examples():
    import doctest

    import bench.hlo

    result = doctest.testmod(bench.hlo, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
