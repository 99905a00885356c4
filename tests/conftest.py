"""Test-session environment: the XLA CPU flag and an offline Menagerie, before JAX loads."""

import os
import pathlib

import esl_mjx  # noqa: F401  (sets XLA_FLAGS before JAX initialises)

_SHARED_MENAGERIE = pathlib.Path(__file__).resolve().parents[1].parent / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and _SHARED_MENAGERIE.is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_SHARED_MENAGERIE)
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
