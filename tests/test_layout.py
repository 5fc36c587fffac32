"""The package's layout holds: imports point one way (no cycle between its modules), no
function or module grows past the size a reader can take in (the aim is 60 and 400 lines; the
limits here are 100 and 500), and importing the package loads only the part of jax-md it
uses."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "mpsas_jax"


def _modules():
    mods = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = path
    return mods


def _imports(name, path, mods):
    """The package modules ``name`` imports (``from .x import y``, at any depth)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                dep = sub if sub in mods else target
                if dep in mods and dep != name:
                    out.add(dep)
    return out


def test_no_import_cycle():
    mods = _modules()
    graph = {name: _imports(name, path, mods) for name, path in mods.items()}
    state, cycles = {}, []

    def visit(u, stack):
        state[u] = "open"
        stack.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == "open":
                cycles.append(stack[stack.index(v) :] + [v])
            elif v not in state:
                visit(v, stack)
        stack.pop()
        state[u] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name, [])
    assert not cycles, cycles


def test_functions_and_modules_stay_small():
    long_functions, long_modules = [], []
    for name, path in _modules().items():
        text = path.read_text()
        if len(text.splitlines()) > 500:
            long_modules.append((name, len(text.splitlines())))
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 100:
                    long_functions.append((f"{name}.{node.name}", n))
    assert not long_modules, long_modules
    assert not long_functions, long_functions


_IMPORT_CHECK = """
import sys
import mpsas_jax
loaded = sorted(k for k in sys.modules if k.startswith("jax_md"))
assert "jax_md.rigid_body" not in loaded, loaded
import jax_md
from jax_md import simulate
assert callable(jax_md.energy.soft_sphere) and callable(simulate.nve)
try:
    jax_md.no_such_module
except AttributeError:
    print("OK", loaded)
"""


def test_import_loads_only_jax_md_partition():
    """``import mpsas_jax`` loads jax-md's neighbour lists and what they need, not the whole
    package (its ``rigid_body`` module compiles about 120 XLA programs at import: 8-9 s on a
    2-core CPU); the rest of jax-md still imports on first use."""
    out = subprocess.run(
        [sys.executable, "-c", _IMPORT_CHECK], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert (
        "OK ['jax_md', 'jax_md.dataclasses', 'jax_md.partition', 'jax_md.space', 'jax_md.util']"
        in out.stdout
    )
