"""Sets the XLA CPU flag that MJX needs, before JAX initialises its CPU backend.

Without ``--xla_cpu_use_fusion_emitters=false`` MJX on the CPU is about 1000x slower
(batch-64 Panda step: ~26 instead of ~50 000 env-steps/s, measured here). The flag only
takes effect if it is in ``XLA_FLAGS`` before the first JAX computation, so importing
``esl_mjx`` sets it; a flag the user already chose is left alone.
"""

import os

_FLAG = "--xla_cpu_use_fusion_emitters=false"

if "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _FLAG).strip()
