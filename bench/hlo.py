"""The static size of a compiled XLA program, read from its HLO text: on any backend a proxy for the
kernels a GPU launches."""

from __future__ import annotations

import re

__all__ = ["hlo_size"]

_INSTRUCTION = re.compile(r"^\s+(?:ROOT\s+)?%?[\w.\-]+\s+=\s+(.*)$")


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
