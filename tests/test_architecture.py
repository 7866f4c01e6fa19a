"""The layout the architecture promises, checked from the source: import direction, no cycles, short functions."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Top-level package folders: the core, the built-in plugin packages and the posts.
PACKAGE_ROOTS = {"csfc_core": ROOT, **{p.name: ROOT / "plugins" for p in (ROOT / "plugins").glob("csfc_*")},
                 **{p.name: ROOT / "postprocessors" for p in (ROOT / "postprocessors").glob("csfc_*")}}
PLUGIN_PACKAGES = set(PACKAGE_ROOTS) - {"csfc_core"}
#: Core sub-packages, in the order they may import each other: a layer imports only layers before it.
CORE_LAYERS = ("contracts", "stages", "output", "drivers")
LONGEST_FUNCTION = 80


def modules() -> dict[str, Path]:
    out = {}
    for package, root in PACKAGE_ROOTS.items():
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


MODULES = modules()


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _resolve(module: str, path: Path, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    base = package[: len(package) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def imports(module: str, path: Path, *, module_level_only: bool) -> set[str]:
    """Modules of the project that ``module`` imports (at import time only, if asked)."""
    found: set[str] = set()

    def visit(body, top: bool) -> None:
        for node in body:
            if isinstance(node, ast.If) and _is_type_checking(node):
                continue
            if isinstance(node, ast.Import):
                found.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                target = _resolve(module, path, node)
                found.add(target)
                found.update(f"{target}.{alias.name}" for alias in node.names)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) and module_level_only:
                continue
            for field in ("body", "orelse", "finalbody", "handlers"):
                inner = getattr(node, field, None)
                if isinstance(inner, list):
                    visit(inner, top)

    visit(ast.parse(path.read_text(encoding="utf-8")).body, True)
    return {name for name in found if name in MODULES}


@pytest.mark.parametrize("module_level_only", [True, False], ids=["at-import", "with-function-imports"])
def test_no_import_cycle(module_level_only):
    """No cycle among the imports a module runs when it is imported, nor among all its imports
    (those inside functions too): a lazy import must not hide a dependency that runs both ways."""
    graph = {m: imports(m, p, module_level_only=module_level_only) - {m} for m, p in MODULES.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt):] + [nxt]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_follow_the_layers(module):
    """No plugin package imports another (they meet through the registry), the core imports no
    plugin, and the core's layers import only downwards: contracts <- stages <- output <- drivers."""
    package = module.split(".")[0]
    used = imports(module, MODULES[module], module_level_only=False)
    foreign = sorted(m for m in used if m.split(".")[0] in PLUGIN_PACKAGES and m.split(".")[0] != package)
    assert not foreign, f"{module} imports {foreign}; go through the registry instead"
    if package == "csfc_core" and module.count(".") >= 1:
        layer = module.split(".")[1]
        if layer in CORE_LAYERS:
            allowed = set(CORE_LAYERS[: CORE_LAYERS.index(layer) + 1])
            upward = sorted(m for m in used if m.startswith("csfc_core.") and m.split(".")[1] in CORE_LAYERS
                            and m.split(".")[1] not in allowed)
            assert not upward, f"{module} ({layer}) imports {upward} from a later layer"


def test_the_checks_see_imports():
    """The checks above are only as good as the import reader: it must see these."""
    assert "csfc_core.contracts.errors" in imports(
        "csfc_core.drivers.steps", MODULES["csfc_core.drivers.steps"], module_level_only=True
    )
    assert "csfc_core.stages.kinematic_error" in imports(
        "csfc_core.drivers.steps", MODULES["csfc_core.drivers.steps"], module_level_only=False
    )
    assert "csfc_core.stages.kinematic_error" not in imports(
        "csfc_core.drivers.steps", MODULES["csfc_core.drivers.steps"], module_level_only=True
    )


@pytest.mark.parametrize("module", sorted(MODULES))
def test_functions_are_short(module):
    """Hard-to-follow functions are split; a function over the limit fails here, naming itself."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    long = [
        f"{node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for node in ast.walk(tree)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 > LONGEST_FUNCTION
    ]
    assert not long, f"{module}: {', '.join(long)} over {LONGEST_FUNCTION} lines"
