"""The package's imports run one way: core -> Mitsuba integration -> peers and experiments ->
report -> CLI. Checked on the installed package's source files (every import statement, also
the ones inside functions), and by what `import bbh, bbh.mitsuba` really loads."""
from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest


# Bottom to top; a module belongs to the longest matching prefix (bbh and the rest: core).
LAYERS = ("bbh", "bbh.mitsuba", "bbh.comparisons", "bbh.comparisons.report", "bbh.cli")


def layer(module: str) -> int:
    best = 0
    for i, prefix in enumerate(LAYERS):
        if module == prefix or module.startswith(prefix + "."):
            best = i if len(prefix) >= len(LAYERS[best]) else best
    return best


def _package_dir(name: str) -> Path:
    spec = importlib.util.find_spec(name)
    assert spec is not None and spec.origin, f"{name} is not installed"
    return Path(spec.origin).parent


def package_modules() -> dict[str, Path]:
    """module name -> file, for every module of bbh and bbh.comparisons as installed (compiled
    extensions such as bbh._core included: they import nothing of ours)."""
    out = {}
    for pkg in ("bbh", "bbh.comparisons"):
        root = _package_dir(pkg)
        # Compiled extensions may sit in another folder of the package's path (editable installs).
        spec = importlib.util.find_spec(pkg)
        for loc in spec.submodule_search_locations or ():
            for f in [*Path(loc).glob("*.so"), *Path(loc).glob("*.pyd")]:
                out.setdefault(f"{pkg}.{f.name.split('.')[0]}", f)
        for f in sorted([*root.rglob("*.py"), *root.rglob("*.so"), *root.rglob("*.pyd")]):
            rel = f.relative_to(root)
            parts = list(rel.parent.parts) + [rel.name.split(".")[0]]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out.setdefault(".".join([pkg] + parts), f)
    return out


def _is_package(module: str, files: dict[str, Path]) -> bool:
    return files[module].name == "__init__.py"


def imports_of(module: str, files: dict[str, Path]) -> set[str]:
    """The package modules `module` imports (targets resolved to the deepest known module)."""
    if files[module].suffix != ".py":
        return set()
    tree = ast.parse(files[module].read_text(), filename=str(files[module]))
    base = module if _is_package(module, files) else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base.split(".")
                anchor = anchor[:len(anchor) - (node.level - 1)]
                src = ".".join(anchor + ([node.module] if node.module else []))
            else:
                src = node.module
            targets = [f"{src}.{a.name}" if f"{src}.{a.name}" in files else src for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in files:  # e.g. bbh.mitsuba.render.render_file -> bbh.mitsuba.render
                t = t.rpartition(".")[0]
            if t and t.split(".")[0] == "bbh" and t != module:
                found.add(t)
    return found


@pytest.fixture(scope="module")
def graph():
    files = package_modules()
    return {m: imports_of(m, files) for m in files}


def test_the_walk_sees_every_layer(graph):
    assert {LAYERS[layer(m)] for m in graph} == set(LAYERS)
    assert "bbh.comparisons.stability" in graph and "bbh.arrays" in graph
    assert not any(m.startswith("bbh.stability") for m in graph), "the stability suite is an experiment"


def test_no_module_imports_a_layer_above_its_own(graph):
    upward = sorted(f"{m} ({LAYERS[layer(m)]}) imports {t} ({LAYERS[layer(t)]})"
                    for m, targets in graph.items() for t in targets if layer(t) > layer(m))
    assert not upward, "\n".join(upward)


def test_no_import_cycles(graph):
    # Tarjan's strongly connected components; any component of more than one module is a cycle.
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, cycles


def test_core_and_cuda_share_one_array_module(graph):
    assert "bbh.core" not in graph["bbh.cuda"]
    assert "bbh.arrays" in graph["bbh.core"] and "bbh.arrays" in graph["bbh.cuda"]


def test_the_checker_catches_an_upward_import_and_a_cycle(tmp_path):
    """The walk itself can fail: a fake package with an upward import and a cycle."""
    files = {"bbh": tmp_path / "bbh" / "__init__.py", "bbh.core": tmp_path / "bbh" / "core.py",
             "bbh.meshes": tmp_path / "bbh" / "meshes.py", "bbh.cli": tmp_path / "bbh" / "cli" / "__init__.py"}
    for f in files.values():
        f.parent.mkdir(parents=True, exist_ok=True)
    files["bbh"].write_text("")
    files["bbh.core"].write_text("def f():\n    from .cli import main\n    from . import meshes\n")
    files["bbh.meshes"].write_text("from bbh.core import f\n")
    files["bbh.cli"].write_text("")
    g = {m: imports_of(m, files) for m in files}
    assert g["bbh.core"] == {"bbh.cli", "bbh.meshes"} and g["bbh.meshes"] == {"bbh.core"}
    assert layer("bbh.cli") > layer("bbh.core")


def _run(code: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_importing_the_library_loads_no_experiments_and_no_cli(tmp_path):
    code = ("import sys, numpy as np\n"
            "import bbh, bbh.mitsuba\n"
            "v, f = bbh.icosahedron()\n"
            "bbh.BBH(v, f).trace(np.zeros((4, 3), np.float32) + 5, -np.ones((4, 3), np.float32))\n"
            "bad = sorted(m for m in sys.modules if m.startswith(('bbh.comparisons', 'bbh.cli', 'comparisons')))\n"
            "print(len(sys.modules)); assert not bad, bad\n")
    proc = _run(code, tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_there_is_no_top_level_comparisons_package(tmp_path):
    proc = _run("import comparisons", tmp_path)
    assert proc.returncode != 0 and "No module named 'comparisons'" in proc.stderr
    proc = _run("import bbh.comparisons.stability, bbh.comparisons.report", tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
