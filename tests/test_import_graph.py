"""The import graph of the project's packages: no cycles, and the controller stands alone.

Every ``import`` and ``from ... import`` is an edge, at module level and inside functions
alike, and so is a module named by a string literal to ``importlib.import_module`` or to the
command line's ``_delegate``. ``from pkg import name`` is an edge to ``pkg.name`` when that is
a module of the project, else to ``pkg``; importing ``a.b.c`` also runs ``a.b``'s
``__init__``, which is an edge too unless the importer lives in ``a.b`` itself. The graph is
read from the source files (nothing is imported), so an import that only runs on some path
counts too.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"eha_ctrl": ROOT / "src" / "eha_ctrl", "can_db": ROOT / "can_db",
            "firmware_model": ROOT / "firmware_model", "hil": ROOT / "hil",
            "recordings": ROOT / "recordings", "diagnosis": ROOT / "diagnosis"}
DYNAMIC = {"import_module", "_delegate"}


def _modules() -> dict[str, Path]:
    mods: dict[str, Path] = {}
    for name, base in PACKAGES.items():
        for path in base.rglob("*.py"):
            rel = path.relative_to(base).with_suffix("")
            parts = [name, *rel.parts]
            if parts[-1] == "__init__":
                parts.pop()
            mods[".".join(parts)] = path
    return mods


def _imported(tree: ast.AST, module: str, is_pkg: bool, mods: dict[str, Path]) -> Iterator[str]:
    package = module if is_pkg else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            for a in node.names:
                sub = f"{base}.{a.name}"
                yield sub if sub in mods else base
        elif (isinstance(node, ast.Call) and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
              and (getattr(node.func, "id", None) in DYNAMIC
                   or getattr(node.func, "attr", None) in DYNAMIC)):
            yield node.args[0].value


def graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports."""
    mods = _modules()
    edges: dict[str, set[str]] = {}
    for mod, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        names = _imported(tree, mod, path.name == "__init__.py", mods)
        targets = {t for t in names if t in mods and t != mod}
        edges[mod] = targets | {p for t in targets for p in _inits(t, mod)}
    return edges


def _inits(target: str, importer: str) -> Iterator[str]:
    """The package ``__init__`` modules importing ``target`` runs that ``importer``'s own
    packages have not run already."""
    parts = target.split(".")
    for k in range(1, len(parts)):
        pkg = ".".join(parts[:k])
        if importer != pkg and not importer.startswith(pkg + "."):
            yield pkg


def _cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(edges.get(m, ())):
            if state.get(n) == 1:
                return [*stack[stack.index(n):], n]
            if n not in state and (found := visit(n)):
                return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(edges):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_the_module_graph_has_no_cycle() -> None:
    cycle = _cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_package_graph_has_no_cycle() -> None:
    top: dict[str, set[str]] = {}
    for m, targets in graph().items():
        top.setdefault(m.split(".")[0], set()).update(
            t.split(".")[0] for t in targets if t.split(".")[0] != m.split(".")[0])
    cycle = _cycle(top)
    assert cycle is None, "package cycle: " + " -> ".join(cycle or [])


def test_the_controller_imports_only_itself_and_the_protocol() -> None:
    outside = {(m, t) for m, ts in graph().items() if m.split(".")[0] == "eha_ctrl"
               for t in ts if t.split(".")[0] not in ("eha_ctrl", "can_db")}
    assert not outside, sorted(outside)


def test_the_protocol_package_imports_no_project_code() -> None:
    outside = {(m, t) for m, ts in graph().items() if m.split(".")[0] == "can_db"
               for t in ts if t.split(".")[0] != "can_db"}
    assert not outside, sorted(outside)


def test_the_diagnosis_never_imports_the_rig() -> None:
    rig = {(m, t) for m, ts in graph().items() if m.split(".")[0] == "diagnosis"
           for t in ts if t.split(".")[0] in ("hil", "firmware_model")}
    assert not rig, sorted(rig)


def test_a_cycle_is_found() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
