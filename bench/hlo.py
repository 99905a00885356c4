"""The size of a compiled XLA program, read from its HLO text: statically (:func:`hlo_size`) and as run
(:func:`hlo_executed`, loop bodies weighted by their trip counts); on any backend a proxy for the kernels
a GPU launches and the loop iterations it waits on."""

from __future__ import annotations

import re
from collections import Counter

__all__ = ["hlo_size", "hlo_executed"]

_INSTRUCTION = re.compile(r"^\s+(?:ROOT\s+)?%?[\w.\-]+\s+=\s+(.*)$")
_HEADER = re.compile(r"^(?:ENTRY\s+)?%?([\w.\-]+)\s+\(.*\{\s*$")
_TRIPS = re.compile(r'"known_trip_count":\{"n":"(\d+)"\}')
_OP_NAME = re.compile(r'op_name="([^"]*)"')
# Instructions that launch nothing themselves: plumbing, and control flow whose callees are counted instead.
_NO_KERNEL = frozenset(("parameter", "constant", "tuple", "get-tuple-element", "bitcast", "while", "conditional",
                        "call", "opt-barrier", "after-all", "add-dependency"))


def _opcode(rhs: str) -> str:
    """The opcode of an HLO instruction's right-hand side ``shape opcode(operands), attributes``."""
    i = 0
    if rhs.startswith("("):  # a tuple shape: skip to its closing parenthesis
        depth = 0
        for i, ch in enumerate(rhs):
            depth += ch == "("
            depth -= ch == ")"
            if depth == 0:
                break
    i = rhs.index(" ", i)
    return rhs[i + 1:].split("(", 1)[0].strip()


def hlo_size(text: str) -> dict[str, int]:
    """HLO instructions (of every computation, fused ones included) and fusion instructions in the text
    of a compiled program (``jax.jit(f).lower(...).compile().as_text()``). A static size: a loop body
    counts once however many times it runs.

    >>> hlo_size('''HloModule m
    ...
    ... %fused_computation (p: f32[8]) -> f32[8] {
    ...   %p = f32[8]{0} parameter(0)
    ...   ROOT %s = f32[8]{0} sine(%p)
    ... }
    ...
    ... ENTRY %main (x: f32[8]) -> (f32[8], f32[8]) {
    ...   %x = f32[8]{0} parameter(0)
    ...   %fusion = f32[8]{0} fusion(%x), kind=kLoop, calls=%fused_computation
    ...   %sort = f32[8]{0} sort(%fusion), dimensions={0}
    ...   ROOT %t = (f32[8]{0}, f32[8]{0}) tuple(%fusion, %sort)
    ... }''')
    {'instructions': 6, 'fusions': 1}
    """
    ops = [_opcode(m.group(1)) for m in map(_INSTRUCTION.match, text.splitlines()) if m]
    return {"instructions": len(ops), "fusions": ops.count("fusion")}


def _computations(text: str) -> tuple[dict[str, list[str]], str]:
    """The instruction lines of every computation by name, and the entry computation's name."""
    comps, entry, name = {}, "", None
    for line in text.splitlines():
        if name is None:
            m = _HEADER.match(line)
            if m:
                name = m.group(1)
                comps[name] = []
                entry = name if line.startswith("ENTRY") else entry
        elif line.startswith("}"):
            name = None
        else:
            comps[name].append(line)
    return comps, entry


def _callee(rhs: str, key: str) -> str:
    m = re.search(key + r"=%?([\w.\-]+)", rhs)
    return m.group(1) if m else ""


def _expanded_scatter(rhs: str) -> bool:
    """A ``while`` that XLA's scatter expander made of a scatter (the CPU backend's; a GPU runs the scatter as
    one kernel): its ``op_name`` ends in the scatter's."""
    where = _OP_NAME.search(rhs)
    return bool(where) and where.group(1).rsplit("/", 1)[-1].startswith("scatter")


def _scope(rhs: str, scopes: tuple[str, ...]) -> tuple[str, str]:
    """``(pass, scope)`` of an instruction by its ``op_name`` (see :func:`hlo_executed`)."""
    where = _OP_NAME.search(rhs)
    path = where.group(1) if where else ""
    return "bwd" if "transpose(" in path else "fwd", next((s for s in reversed(path.split("/")) if s in scopes), "")


def hlo_executed(text: str, scopes: tuple[str, ...] = ()) -> dict:
    """What one call of a compiled program runs: ``kernels`` (instructions that launch work: fusions, custom
    calls, unfused ops; in loop bodies times the loop's trip count, in a conditional its largest branch),
    ``iterations`` (while-loop iterations: on a GPU without command buffers each one returns to the host
    for its predicate), ``unknown_trips`` (loops with no known trip count, counted once), and
    ``by_scope``: kernels per ``(pass, scope)``, loop iterations per ``("loop", pass, scope)`` of the
    loop's own ``op_name``, and the scatters and gathers among the kernels per ``("scatter" | "gather", pass,
    scope)``. A loop that XLA's CPU scatter expander made (its ``op_name`` ends in ``scatter``) counts as
    one scatter kernel, as a GPU runs it, not as a loop. ``pass`` is ``"bwd"`` where the ``op_name`` has a ``transpose(`` (the reverse
    pass) and ``"fwd"`` otherwise, ``scope`` the last of ``scopes`` in it (``jax.named_scope`` names; ``""``
    if none).

    >>> hlo_executed('''HloModule m
    ...
    ... %body (p: (s32[], f32[8])) -> (s32[], f32[8]) {
    ...   %p = (s32[], f32[8]{0}) parameter(0)
    ...   %i = s32[] get-tuple-element(%p), index=0
    ...   %x = f32[8]{0} get-tuple-element(%p), index=1
    ...   %s = f32[8]{0} fusion(%x), kind=kLoop, calls=%f, metadata={op_name="jit(g)/while/body/ik/sin"}
    ...   %c = f32[8]{0} sort(%s), dimensions={0}, metadata={op_name="jit(g)/while/body/pen/sort"}
    ...   ROOT %t = (s32[], f32[8]{0}) tuple(%i, %c)
    ... }
    ...
    ... ENTRY %main (x: (s32[], f32[8])) -> (s32[], f32[8]) {
    ...   %x = (s32[], f32[8]{0}) parameter(0)
    ...   ROOT %w = (s32[], f32[8]{0}) while(%x), condition=%cond, body=%body, backend_config={"known_trip_count":{"n":"5"}}
    ... }''', scopes=("ik", "pen"))
    {'kernels': 10, 'iterations': 5, 'unknown_trips': 0, 'by_scope': {('fwd', 'ik'): 5, ('fwd', 'pen'): 5, ('loop', 'fwd', ''): 5}}
    """
    comps, entry = _computations(text)
    memo: dict[str, tuple] = {}

    def run(name: str) -> tuple[int, int, int, Counter]:
        if name in memo:
            return memo[name]
        memo[name] = (0, 0, 0, Counter())  # a recursive reference (none in XLA's output) counts nothing
        kernels = iterations = unknown = 0
        scoped: Counter = Counter()

        def add(sub: tuple, times: int) -> None:
            nonlocal kernels, iterations, unknown
            kernels += times * sub[0]
            iterations += times * sub[1]
            unknown += sub[2]
            scoped.update({k: times * v for k, v in sub[3].items()})

        for line in comps.get(name, ()):
            m = _INSTRUCTION.match(line)
            if not m:
                continue
            rhs = m.group(1)
            op = _opcode(rhs)
            if op == "while" and _expanded_scatter(rhs):  # XLA's CPU scatter expander: one kernel on a GPU
                kernels += 1
                scoped[("scatter",) + _scope(rhs, scopes)] += 1
            elif op == "while":
                trips = _TRIPS.search(rhs)
                n = int(trips.group(1)) if trips else 1
                unknown += trips is None
                iterations += n
                scoped[("loop",) + _scope(rhs, scopes)] += n
                add(run(_callee(rhs, "body")), n)
                add(run(_callee(rhs, "condition")), n + 1)
            elif op == "conditional":
                listed = re.search(r"branch_computations=\{([^}]*)\}", rhs)
                names = (re.findall(r"%?([\w.\-]+)", listed.group(1)) if listed else
                         [_callee(rhs, "true_computation"), _callee(rhs, "false_computation")])
                add(max((run(b) for b in names), key=lambda r: r[0]), 1)
            elif op == "call":
                add(run(_callee(rhs, "to_apply")), 1)
            elif op not in _NO_KERNEL:
                kernels += 1
                key = _scope(rhs, scopes)
                scoped[key] += 1
                if op in ("scatter", "gather"):
                    scoped[(op,) + key] += 1
        memo[name] = (kernels, iterations, unknown, scoped)
        return memo[name]

    k, i, u, s = run(entry)
    return {"kernels": k, "iterations": i, "unknown_trips": u, "by_scope": dict(sorted(s.items()))}
