"""Sets the XLA CPU flag that MJX needs, before JAX initialises its CPU backend.

Without ``--xla_cpu_use_fusion_emitters=false`` MJX on the CPU is about 1000x slower
(batch-64 Panda step: ~26 instead of ~50 000 env-steps/s with jaxlib 0.10.2; docs/environment.md,
pitfall 1).
The flag only takes effect if it is in ``XLA_FLAGS`` before the first JAX computation, so
importing ``esl_mjx`` sets it; a flag the user already chose is left alone. jaxlib 0.11
dropped the flag and aborts on unknown XLA flags, so it is only added for jaxlib < 0.11.
"""

import os
from importlib import metadata

_FLAG = "--xla_cpu_use_fusion_emitters=false"


def _jaxlib_knows_flag() -> bool:
    try:
        major, minor = (int(p) for p in metadata.version("jaxlib").split(".")[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return False
    return (major, minor) < (0, 11)


if "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", "") and _jaxlib_knows_flag():
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _FLAG).strip()
