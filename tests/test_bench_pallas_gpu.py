"""bench.pallas_gpu, the GPU script's correctness check, as its CPU dry run (Pallas interpret mode) at toy
sizes: the Pallas product, the fused leaky step and their gradients against the gather and a dense
HIGHEST-precision product; the record written as it goes; a wrong transpose caught."""

import json

import jax.numpy as jnp

from bench import pallas_gpu
from esl_mjx.models import reservoir as R


def test_dry_run_checks_both_topologies_and_writes_the_record(tmp_path):
    out = tmp_path / "kernel.json"
    assert pallas_gpu.main(["--nodes", "200", "--p", "0.02", "--batch", "1", "64", "--json", str(out)]) == 0
    rec = json.loads(out.read_text())
    assert rec["ok"] and rec["worst_error"] < 1e-5
    assert {(c["topology"], c["batch"]) for c in rec["checks"]} == {(t, b) for t in ("bernoulli", "fixed")
                                                                    for b in (1, 64)}
    assert len(rec["checks"]) == 2 * 2 * 6


def test_check_catches_a_wrong_transpose():
    res = R.build_reservoir(0, n=120, p=0.05, topology="bernoulli")
    bad = res._replace(w=res.w._replace(t_values=2.0 * res.w.t_values))  # the backward pass's matrix
    e = pallas_gpu.check(bad, 4)
    assert e["Wx"]["vs_dense"] < 1e-5  # the forward product does not use the transpose
    ref = float(jnp.max(jnp.abs(res.w.values)))
    assert e["W^T g"]["vs_dense"] > 1e-2 * ref  # its gradient does
