"""Import layering: no cycle, and every import points down the layers of the README's Layout section.

Every ``.py`` under esl_mjx, robots, tasks, train, eval, bench and studies is parsed with ``ast``;
every import counts, at any depth (inside functions too: a lazy import is still a dependency). The rules:

- ``robots`` imports nothing of ours (``robots`` < ``esl_mjx`` < ``tasks`` < the command lines);
- the library ``esl_mjx`` never imports ``tasks``, ``train``, ``eval``, ``bench`` or ``tests``;
- ``tasks`` imports no command line and no test;
- ``train``, ``eval``, ``bench`` import no ``tests`` and no other command-line package, except
  ``train.configs`` (configs as code), which any command line may import;
- a study (``studies.<name>``) imports only ``esl_mjx``, ``robots``, ``tasks``, ``train.configs``,
  its own modules and the ``studies`` package (the dispatcher), never another study; nothing outside
  ``studies`` imports a study;
- inside esl_mjx, ``errors`` and ``_xla_flags`` < ``run`` < ``data`` < ``models`` < ``learn`` <
  {``multitask``, ``sim``} < ``report``: a module imports its own subpackage or lower ones only
  (``multitask`` and ``sim`` not each other); the package facade ``esl_mjx/__init__.py`` sits on top.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("esl_mjx", "robots", "tasks", "train", "eval", "bench", "studies")
CLI = ("train", "eval", "bench")
TOP = 99  # rank of the facade esl_mjx/__init__.py
RANK = {"errors": 0, "_xla_flags": 0, "run": 1, "data": 2, "models": 3, "learn": 4, "multitask": 5, "sim": 5,
        "report": 6}
MAY_IMPORT = {"robots": {"robots"}, "esl_mjx": {"esl_mjx", "robots"}, "tasks": {"tasks", "esl_mjx", "robots"}}
STUDY_MAY_IMPORT = {"esl_mjx", "robots", "tasks"}  # besides train.configs, its own modules and the studies package


# ---------------------------------------------------------------- the checker
def module_name(root: pathlib.Path, path: pathlib.Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(source: str, module: str, is_package: bool) -> set[str]:
    """Absolute dotted names imported anywhere in ``source``; ``from a import b`` gives ``a.b`` (the module
    ``a.b`` if there is one, else ``a``: :func:`import_graph` takes the longest known prefix)."""
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = module.split(".") if is_package else module.split(".")[:-1]
                pkg = pkg[: len(pkg) - node.level + 1]
                base = ".".join([*pkg, base] if base else pkg)
            out |= {base if a.name == "*" else f"{base}.{a.name}" for a in node.names}
    return out


def import_graph(root: pathlib.Path, packages=PACKAGES) -> dict[str, set[str]]:
    """Module -> the modules of ``packages`` (and ``tests.*``) it imports, by longest known prefix."""
    files = {module_name(root, p): p for pkg in packages if (root / pkg).is_dir() for p in (root / pkg).rglob("*.py")}
    tests = {p.stem for p in (root / "tests").glob("*.py")} if (root / "tests").is_dir() else set()
    graph = {}
    for mod, path in files.items():
        targets = set()
        for name in imports_of(path.read_text(), mod, path.name == "__init__.py"):
            parts = name.split(".")
            if parts[0] == "tests" or (len(parts) == 1 and parts[0] in tests):
                targets.add("tests" if parts[0] == "tests" else f"tests.{parts[0]}")
                continue
            known = next((".".join(parts[:i]) for i in range(len(parts), 0, -1) if ".".join(parts[:i]) in files), None)
            if known is not None and known != mod:
                targets.add(known)
        graph[mod] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles: strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _rank(mod: str) -> tuple[int, str]:
    """(rank, subpackage) of an esl_mjx module; an unranked subpackage is ranked None (reported)."""
    parts = mod.split(".")
    if len(parts) == 1:
        return TOP, ""
    return RANK.get(parts[1]), parts[1]


def _study(mod: str) -> str | None:
    """The study a module of ``studies`` belongs to (``studies.arm.report`` -> ``arm``); None for the package's own."""
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 and parts[1] != "__main__" else None


def _configs(target: str) -> bool:
    return (target + ".").startswith("train.configs.")


def violations(graph: dict[str, set[str]]) -> list[str]:
    """Every import that breaks a rule of the module docstring, as ``"importer -> imported: why"``."""
    out = []
    for mod in sorted(graph):
        pkg = mod.split(".")[0]
        for target in sorted(graph[mod]):
            tpkg = target.split(".")[0]
            if tpkg == "tests":
                out.append(f"{mod} -> {target}: imports tests")
            elif tpkg == "studies" and pkg != "studies":
                out.append(f"{mod} -> {target}: {pkg} imports a study")
            elif pkg == "studies" and tpkg == "studies":
                if _study(mod) is not None and _study(target) not in (None, _study(mod)):  # the package (dispatcher) may
                    out.append(f"{mod} -> {target}: a study imports another study")
            elif pkg == "studies" and tpkg not in STUDY_MAY_IMPORT and not _configs(target):
                out.append(f"{mod} -> {target}: a study may import only {', '.join(sorted(STUDY_MAY_IMPORT))}, "
                           "train.configs and its own modules")
            elif pkg in MAY_IMPORT and tpkg not in MAY_IMPORT[pkg]:
                out.append(f"{mod} -> {target}: {pkg} may import only {', '.join(sorted(MAY_IMPORT[pkg]))}")
            elif pkg in CLI and tpkg in CLI and tpkg != pkg and not _configs(target):
                out.append(f"{mod} -> {target}: a command line imports another command-line package")
            elif pkg == "esl_mjx" and tpkg == "esl_mjx":
                (ra, sa), (rb, sb) = _rank(mod), _rank(target)
                if ra is None or rb is None:
                    out.append(f"{mod} -> {target}: subpackage {sa if ra is None else sb!r} has no rank in RANK")
                elif sa != sb and rb >= ra:
                    out.append(f"{mod} -> {target}: {sa or 'esl_mjx'} (rank {ra}) imports {sb or 'esl_mjx'} (rank {rb})")
    return out


# ---------------------------------------------------------------- the checker can fail
def _tree(tmp_path: pathlib.Path, files: dict[str, str]) -> pathlib.Path:
    for rel, text in files.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return tmp_path


def test_checker_finds_a_cycle_and_upward_imports(tmp_path):
    root = _tree(tmp_path, {
        "esl_mjx/__init__.py": "from esl_mjx import errors\n",
        "esl_mjx/errors.py": "",
        "esl_mjx/run/__init__.py": "",
        "esl_mjx/run/store.py": "def f():\n    from esl_mjx.data import lasa  # upward, inside a function\n",
        "esl_mjx/data/__init__.py": "",
        "esl_mjx/data/lasa.py": "from ..run import store\nfrom esl_mjx.errors import *\n",  # relative, down
        "esl_mjx/sim/__init__.py": "", "esl_mjx/sim/w.py": "import esl_mjx.multitask.m\n",  # sideways
        "esl_mjx/multitask/__init__.py": "", "esl_mjx/multitask/m.py": "import numpy\n",
        "esl_mjx/weird/__init__.py": "", "esl_mjx/weird/x.py": "from esl_mjx.run import store\n",
        "robots/__init__.py": "from esl_mjx.errors import EslMjxError\n",
        "train/__init__.py": "", "train/configs/__init__.py": "", "train/a.py": "import train.configs\nimport eval.b\n",
        "eval/__init__.py": "", "eval/b.py": "import point_writer\nfrom tests import finite_differences\n",
        "tests/point_writer.py": "",
    })  # fmt: skip
    graph = import_graph(root)
    assert graph["esl_mjx.data.lasa"] == {"esl_mjx.run.store", "esl_mjx.errors"}
    assert cycles(graph) == [["esl_mjx.data.lasa", "esl_mjx.run.store"]]
    v = violations(graph)
    assert v == [
        "esl_mjx.run.store -> esl_mjx.data.lasa: run (rank 1) imports data (rank 2)",
        "esl_mjx.sim.w -> esl_mjx.multitask.m: sim (rank 5) imports multitask (rank 5)",
        "esl_mjx.weird.x -> esl_mjx.run.store: subpackage 'weird' has no rank in RANK",
        "eval.b -> tests: imports tests",
        "eval.b -> tests.point_writer: imports tests",
        "robots -> esl_mjx.errors: robots may import only robots",
        "train.a -> eval.b: a command line imports another command-line package",
    ], v


def test_checker_keeps_studies_apart_and_out_of_the_library(tmp_path):
    root = _tree(tmp_path, {
        "esl_mjx/__init__.py": "", "esl_mjx/errors.py": "",
        "esl_mjx/report/__init__.py": "", "esl_mjx/report/r.py": "from studies.b import z\n",  # the library
        "train/__init__.py": "", "train/configs/__init__.py": "", "train/configs/c.py": "",
        "train/t.py": "import studies.a.x\n", "eval/__init__.py": "", "eval/e.py": "",
        "studies/__init__.py": "", "studies/__main__.py": "from studies import dispatch\nimport studies.a.x\n",
        "studies/a/__init__.py": "",
        "studies/a/x.py": "import esl_mjx.errors\nfrom train.configs import c\nfrom studies import dispatch\nfrom . import y\n",
        "studies/a/y.py": "def f():\n    from studies.b import z  # another study, lazily\n",
        "studies/a/w.py": "import eval.e\n",
        "studies/b/__init__.py": "", "studies/b/z.py": "from studies.b import __init__\n",
    })  # fmt: skip
    graph = import_graph(root)
    assert graph["studies.a.x"] == {"esl_mjx.errors", "train.configs.c", "studies", "studies.a.y"}
    assert graph["studies.a.y"] == {"studies.b.z"}
    v = violations(graph)
    assert v == [
        "esl_mjx.report.r -> studies.b.z: esl_mjx imports a study",
        "studies.a.w -> eval.e: a study may import only esl_mjx, robots, tasks, train.configs and its own modules",
        "studies.a.y -> studies.b.z: a study imports another study",
        "train.t -> studies.a.x: train imports a study",
    ], v


def test_acyclic_downward_graph_is_clean(tmp_path):
    root = _tree(tmp_path, {
        "esl_mjx/__init__.py": "import esl_mjx.report.t\n", "esl_mjx/errors.py": "",
        "esl_mjx/report/__init__.py": "", "esl_mjx/report/t.py": "from esl_mjx.sim import w\nfrom esl_mjx import errors\n",
        "esl_mjx/sim/__init__.py": "", "esl_mjx/sim/w.py": "import robots\n",
        "robots/__init__.py": "import mujoco\n", "tasks/__init__.py": "import esl_mjx.sim.w, robots\n",
        "bench/__init__.py": "", "bench/b.py": "from train.configs import x\nimport tasks\n",
        "train/__init__.py": "", "train/configs/__init__.py": "", "train/configs/x.py": "",
    })  # fmt: skip
    graph = import_graph(root)
    assert graph["bench.b"] == {"train.configs.x", "tasks"}
    assert cycles(graph) == [] and violations(graph) == []


# ---------------------------------------------------------------- the real tree
@pytest.fixture(scope="module")
def graph():
    return import_graph(ROOT)


def test_the_tree_is_scanned(graph):
    assert len(graph) > 100 and "esl_mjx.learn.pipeline" in graph and "robots.panda_writer" in graph
    assert "studies.arm.report" in graph and "train.configs" in graph["studies.arm.config"]
    assert "esl_mjx.run.run_dir" in graph["esl_mjx.learn.run_dir"]


def test_no_import_cycle(graph):
    assert cycles(graph) == []


def test_every_import_points_down(graph):
    v = violations(graph)
    assert not v, "\n".join(v)
