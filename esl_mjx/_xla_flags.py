"""Sets the XLA CPU flag that MJX needs, before JAX initialises its CPU backend.

Without ``--xla_cpu_use_fusion_emitters=false`` MJX on the CPU is about 1000x slower
(batch-64 Panda step: ~26 instead of ~50 000 env-steps/s with jaxlib 0.10.2; docs/environment.md,
pitfall 1).
The flag only takes effect if it is in ``XLA_FLAGS`` before the first JAX computation, so
importing ``esl_mjx`` sets it; a flag the user already chose is left alone. jaxlib 0.11
dropped the flag and aborts on unknown XLA flags, so it is only added for jaxlib < 0.11.

Importing ``esl_mjx`` also quiets MJX's import: ``mujoco.mjx`` imports its optional Warp backend
(``mujoco.mjx.warp``), which ``print``s "Failed to import warp: ..." and "Failed to import
mujoco_warp: ..." to stdout when the ``warp`` package is absent (as on every CPU machine). A
print passes no logging or warnings filter, so that one module's import runs with stdout held
and those two lines dropped; anything else it prints is passed on.
"""

import contextlib
import importlib.abc
import importlib.machinery
import io
import os
import sys
from importlib import metadata

_FLAG = "--xla_cpu_use_fusion_emitters=false"
_WARP = "mujoco.mjx.warp"
_WARP_NOISE = ("Failed to import warp:", "Failed to import mujoco_warp:")


def _jaxlib_knows_flag() -> bool:
    try:
        major, minor = (int(p) for p in metadata.version("jaxlib").split(".")[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return False
    return (major, minor) < (0, 11)


if "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", "") and _jaxlib_knows_flag():
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _FLAG).strip()


class _QuietWarpImport(importlib.abc.MetaPathFinder):
    """Finds ``mujoco.mjx.warp`` once, as the path finder does, with a loader that drops its two lines."""

    def find_spec(self, name, path, target=None):
        if name != _WARP:
            return None
        sys.meta_path.remove(self)  # one import only
        spec = importlib.machinery.PathFinder.find_spec(name, path, target)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            held = io.StringIO()
            try:
                with contextlib.redirect_stdout(held):
                    run(module)
            finally:
                sys.stdout.write("".join(line for line in held.getvalue().splitlines(keepends=True)
                                         if not line.startswith(_WARP_NOISE)))

        spec.loader.exec_module = exec_module
        return spec


if _WARP not in sys.modules:
    sys.meta_path.insert(0, _QuietWarpImport())
