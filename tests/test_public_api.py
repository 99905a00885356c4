"""Every public name of esl_mjx resolves, and each module's __all__ is honest."""

import importlib
import pkgutil
import subprocess
import sys

import esl_mjx


def test_every_exported_name_imports():
    for name in esl_mjx.__all__:
        assert getattr(esl_mjx, name) is not None, name


def test_every_module_all_names_exist():
    modules = [info for info in pkgutil.walk_packages(esl_mjx.__path__, "esl_mjx.") if not info.ispkg]
    assert len(modules) >= 30, [m.name for m in modules]
    for info in modules:
        if info.name.rsplit(".", 1)[-1].startswith("_"):
            continue
        mod = importlib.import_module(info.name)
        assert hasattr(mod, "__all__"), f"{info.name} has no __all__"
        missing = [n for n in mod.__all__ if not hasattr(mod, n)]
        assert not missing, f"{info.name}.__all__ names missing objects: {missing}"


def test_no_export_shadows_a_submodule():
    modules = {info.name for info in pkgutil.iter_modules(esl_mjx.__path__)}
    assert not modules & set(esl_mjx.__all__)
    from esl_mjx.data import character_image  # modules, not same-named functions
    from esl_mjx.learn import rollout

    assert character_image.__name__ == "esl_mjx.data.character_image" and rollout.__name__ == "esl_mjx.learn.rollout"


def test_unknown_attribute_is_attribute_error():
    try:
        esl_mjx.no_such_name  # noqa: B018
    except AttributeError as e:
        assert "no_such_name" in str(e)
    else:
        raise AssertionError("expected AttributeError")


def test_import_is_light_and_sets_the_cpu_flag():
    code = "import os, sys, esl_mjx; print('jax' in sys.modules, 'mujoco' in sys.modules, os.environ.get('XLA_FLAGS', ''))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PATH": "/usr/bin:/bin"}).stdout.split()
    assert out[:2] == ["False", "False"]
    assert "--xla_cpu_use_fusion_emitters=false" in out[2:]


def test_mjx_imports_quietly_after_esl_mjx():
    """``mujoco.mjx`` prints two "Failed to import warp" lines when the optional ``warp`` package is
    absent; imported after esl_mjx it prints nothing, on either stream, and MJX still works."""
    import os

    code = ("import esl_mjx, mujoco; from mujoco import mjx; import mujoco.mjx.warp as w; "
            "m = mjx.put_model(mujoco.MjModel.from_xml_string('<mujoco/>')); print('warp installed', w.WARP_INSTALLED)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                       env={**os.environ, "JAX_PLATFORMS": "cpu"})
    lines = (p.stdout + p.stderr).splitlines()
    assert not [line for line in lines if "warp" in line.lower() and not line.startswith("warp installed")], lines
    assert lines[-1] in ("warp installed False", "warp installed True"), lines
    if lines[-1].endswith("False"):  # the lines are there without esl_mjx first: the check can fail
        bare = subprocess.run([sys.executable, "-c", "from mujoco import mjx"], capture_output=True, text=True,
                              check=True, env={**os.environ, "JAX_PLATFORMS": "cpu"})
        assert "Failed to import warp" in bare.stdout + bare.stderr
