"""The layering rules of docs/architecture.md §2, checked: product code does not lean on the simulator.

Only `imuarm.sim` itself and the demo (`imuarm.demo`) may import `imuarm.sim`; the `imuarm` command may reach the
simulator and the demo only from inside the function of the subcommand that serves them (a lazy import), so that
`imuarm calibrate`, `teleop`, ... never load it. Both the source (every import statement) and the running
interpreter (what importing each product module actually loads) are checked.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "imuarm"
SIM_SIDE = ("sim", "demo")  # the subpackages that may use the simulator


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _product_files() -> list[Path]:
    files = [p for p in PACKAGE.rglob("*.py") if p.relative_to(PACKAGE).parts[0] not in SIM_SIDE]
    assert len(files) > 40, "the package was not found where this test expects it"
    return sorted(files)


def _imported_modules(node: ast.AST, module: str, is_package: bool) -> list[str]:
    """The absolute names an import statement brings in (relative imports resolved against `module`)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if isinstance(node, ast.ImportFrom):
        base = node.module or ""
        if node.level:
            parts = module.split(".")
            parts = parts[: len(parts) - node.level + (1 if is_package else 0)]
            base = ".".join(parts + ([base] if base else []))
        return [base] + [f"{base}.{a.name}" for a in node.names]
    return []


def _touches_sim_side(name: str) -> bool:
    return any(name == f"imuarm.{s}" or name.startswith(f"imuarm.{s}.") for s in SIM_SIDE)


def _sim_imports(path: Path) -> tuple[list[str], list[str]]:
    """(module-level, function-level) imports of imuarm.sim / imuarm.demo in one file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    module = _module_name(path) if PACKAGE in path.parents else f"imuarm.{path.stem}"
    inside_functions = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inside_functions.update(id(n) for n in ast.walk(fn))
    top, lazy = [], []
    for node in ast.walk(tree):
        for name in _imported_modules(node, module, path.name == "__init__.py"):
            if _touches_sim_side(name):
                (lazy if id(node) in inside_functions else top).append(f"{path.name}:{node.lineno} {name}")
    return top, lazy


def test_no_product_module_imports_the_simulator_or_the_demo_at_module_level():
    offenders = [hit for p in _product_files() for hit in _sim_imports(p)[0]]
    assert offenders == [], "product code imports the simulator side: " + ", ".join(offenders)


def test_only_the_command_line_reaches_the_simulator_and_only_lazily():
    lazy = {str(p.relative_to(PACKAGE)): _sim_imports(p)[1] for p in _product_files()}
    outside_cli = [hit for name, hits in lazy.items() if name != "cli.py" for hit in hits]
    assert outside_cli == [], "only cli.py may import imuarm.sim/imuarm.demo (lazily): " + ", ".join(outside_cli)


def test_the_checker_sees_an_import_of_the_simulator(tmp_path):
    # the test above must be able to fail: a planted module-level and a lazy import are both found
    planted = tmp_path / "planted.py"
    planted.write_text("from imuarm.sim.motion import Hold\nfrom . import x\n\ndef f():\n    import imuarm.demo.cell\n")
    top, lazy = _sim_imports(planted)
    assert top == ["planted.py:1 imuarm.sim.motion", "planted.py:1 imuarm.sim.motion.Hold"]
    assert lazy == ["planted.py:5 imuarm.demo.cell"]


def test_importing_every_product_module_does_not_load_the_simulator():
    modules = [_module_name(p) for p in _product_files()]
    code = (
        "import importlib, json, sys\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m)\n"
        "print(json.dumps(sorted(k for k in sys.modules if k.startswith(('imuarm.sim', 'imuarm.demo')))))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout) == []
