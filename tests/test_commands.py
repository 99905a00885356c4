"""The console scripts of pyproject.toml and ``esl-eval``'s subcommands.

Every ``[project.scripts]`` entry names a module file of this repo and a ``main(argv=None)`` in it;
``esl-eval SUB ARGS`` (``eval/__main__.py``) prints and returns exactly what ``python -m eval.<SUB> ARGS``
does, lists its subcommands with their modules' own first docstring lines, and refuses an unknown one
with one stderr line naming it and exit status 2.
"""

import importlib
import inspect
import json
import pathlib
import subprocess
import sys
import tomllib

import pytest

from eval import __main__ as esl_eval

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCRIPTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


def test_every_planned_command_is_registered():
    assert {"esl-story", "esl-lasa", "esl-multi", "esl-sim", "esl-sweep", "esl-eval", "esl-render", "esl-export",
            "esl-bench", "esl-study"} <= set(SCRIPTS)


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_script_is_a_main_of_a_module_here(name):
    module, _, attr = SCRIPTS[name].partition(":")
    path = ROOT.joinpath(*module.split("."))
    assert path.with_suffix(".py").is_file() or (path / "__init__.py").is_file(), f"{name}: no module {module}"
    fn = getattr(importlib.import_module(module), attr)
    assert callable(fn)
    params = list(inspect.signature(fn).parameters.values())
    assert [(p.name, p.default) for p in params] == [("argv", None)], f"{name}: {module}.{attr}{inspect.signature(fn)}"


def _nested_file(tmp_path) -> pathlib.Path:
    inner = {"0.5,0.75,2,1": 1.0, "0.95,0.75,2,1": 3.0, "0.95,0.75,2,10": 2.0}
    fold = {"fold": 0, "inner": inner, "heldout": {"0.5,0.75,2,1": 2.0, "0.95,0.75,2,1": 9.0, "0.95,0.75,2,10": 4.0},
            "chosen_inner": 1.0, "chosen_heldout": 2.0,
            "chosen": {"spectral_radius": 0.5, "leak": 0.75, "input_scale": 2.0, "ridge": 1.0}}
    path = tmp_path / "nested_S.json"
    path.write_text(json.dumps({"shape": "Sshape", "folds": [fold]}))
    return path


def test_subcommand_prints_and_returns_what_its_module_does(tmp_path, capsys):
    from eval import nested_grid

    path = _nested_file(tmp_path)
    assert nested_grid.main([str(path)]) == 0
    own = capsys.readouterr()
    assert esl_eval.main(["nested-grid", str(path)]) == 0
    assert capsys.readouterr() == own and "| Sshape | 0 | 0 | 0.5 / 0.75 / 2 / 1 |" in own.out
    missing = str(tmp_path / "missing.json")
    assert nested_grid.main([missing]) == 2
    own = capsys.readouterr()
    assert esl_eval.main(["nested-grid", missing]) == 2
    assert capsys.readouterr() == own and missing in own.err


def test_help_lists_each_subcommand_with_its_docstring_line(capsys):
    assert esl_eval.main(["--help"]) == 0
    listing = capsys.readouterr().out
    assert esl_eval.main([]) == 0 and capsys.readouterr().out == listing
    lines = listing.splitlines()
    for sub in esl_eval.SUBCOMMANDS:
        first = importlib.import_module(f"eval.{sub.replace('-', '_')}").__doc__.splitlines()[0]
        assert any(ln.split(None, 1) == [sub, first] for ln in lines), (sub, first)
    assert "render" not in esl_eval.SUBCOMMANDS and "export" not in esl_eval.SUBCOMMANDS  # esl-render, esl-export


def test_unknown_subcommand_is_one_line_and_exit_2(capsys):
    assert esl_eval.main(["sim_tables"]) == 2  # the module's name, not the subcommand's
    out, err = capsys.readouterr()
    assert out == "" and len(err.splitlines()) == 1 and "'sim_tables'" in err and "sim-tables" in err
    p = subprocess.run([sys.executable, "-m", "eval", "bogus", "--x"], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2 and p.stdout == "" and p.stderr.strip().startswith("error:")
    assert len(p.stderr.strip().splitlines()) == 1 and "'bogus'" in p.stderr
