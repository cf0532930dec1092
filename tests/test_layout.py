"""The package's shape: no import circle, data flowing one way between the subpackages, parts a reader can hold."""

from __future__ import annotations

import ast
from pathlib import Path

import iiwa_mj

PACKAGE = Path(iiwa_mj.__file__).resolve().parent

LAYERS: tuple[tuple[str, ...], ...] = (
    ("iiwa_mj._version", "iiwa_mj.errors", "iiwa_mj.out_dir", "iiwa_mj.validation"),
    ("iiwa_mj.arm",),
    ("iiwa_mj.control",),
    ("iiwa_mj.sim",),
    ("iiwa_mj.sweep", "iiwa_mj.view", "iiwa_mj.bench"),
    ("iiwa_mj.cli",),
)
"""The layers, lowest first: a module may import its own layer's modules and lower layers' only.

(``iiwa_mj`` itself, the public API, sits on top: nothing in the package imports it.)"""

MAX_MODULE_LINES = 700
MAX_FUNCTION_CODE_LINES = 100


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    name = ".".join(parts)
    return name.removesuffix(".__init__")


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """Every package module ``path`` imports, anywhere in it (inside functions and ``TYPE_CHECKING`` too)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            raise AssertionError(f"{path}:{node.lineno}: a relative import (these checks read absolute ones)")
        elif isinstance(node, ast.ImportFrom) and node.module:
            # 'from a.b import c' imports a.b, and a.b.c when c is a module.
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        else:
            continue
        found.update(name for name in names if name in modules)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(path, modules) for name, path in modules.items()}


def _layer(module: str) -> int | None:
    for index, layer in enumerate(LAYERS):
        if any(module == prefix or module.startswith(prefix + ".") for prefix in layer):
            return index
    return None


def test_no_module_imports_in_a_circle() -> None:
    """No chain of imports, counting those inside functions, leads from a module back to itself."""
    graph = _graph()
    circles: list[list[str]] = []
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                circles.append(stack[stack.index(nxt) :] + [nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert not circles, "import circles: " + "; ".join(" -> ".join(c) for c in circles)


def test_imports_flow_one_way_between_the_layers() -> None:
    """arm -> control -> sim -> sweep / view / bench -> cli: no module imports a layer above its own, nor the API."""
    wrong = []
    for module, imported in _graph().items():
        if module == "iiwa_mj":
            continue
        own = _layer(module)
        assert own is not None, f"{module} is in no layer of LAYERS"
        for target in imported:
            layer = _layer(target)
            if target == "iiwa_mj" or (layer is not None and layer > own):
                wrong.append(f"{module} imports {target}")
    assert not wrong, "\n".join(sorted(wrong))


def test_the_package_has_at_least_five_subpackages() -> None:
    """The package is arranged by concept: five or more subpackages, each with modules of its own."""
    subpackages = [p.parent for p in PACKAGE.glob("*/__init__.py")]
    with_modules = [p for p in subpackages if len([m for m in p.glob("*.py") if m.name != "__init__.py"]) >= 1]
    assert len(with_modules) >= 5, [p.name for p in subpackages]


def test_no_module_is_over_700_lines() -> None:
    """Every module of the package is at most MAX_MODULE_LINES lines long."""
    sizes = {name: len(path.read_text().splitlines()) for name, path in _modules().items()}
    long = {name: n for name, n in sizes.items() if n > MAX_MODULE_LINES}
    assert not long, long


def _code_lines(node: ast.FunctionDef | ast.AsyncFunctionDef, lines: list[str]) -> int:
    """Lines of code in a function: its lines, less its docstring, blank lines and comment lines."""
    skip: set[int] = set()
    body = node.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        if isinstance(body[0].value.value, str):
            skip.update(range(body[0].lineno, body[0].end_lineno + 1))  # type: ignore[operator]
    first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
    count = 0
    for number in range(first, node.end_lineno + 1):  # type: ignore[operator]
        text = lines[number - 1].strip()
        if number in skip or not text or text.startswith("#"):
            continue
        count += 1
    return count


def test_no_function_is_over_100_lines_of_code() -> None:
    """Every function and method has at most MAX_FUNCTION_CODE_LINES lines of code (docstring, blanks, comments out)."""
    long = {}
    for name, path in _modules().items():
        lines = path.read_text().splitlines()
        for node in ast.walk(ast.parse("\n".join(lines))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                if (n := _code_lines(node, lines)) > MAX_FUNCTION_CODE_LINES:
                    long[f"{name}.{node.name}"] = n
    assert not long, long


def test_every_name_in_all_exists() -> None:
    """Each name the public API lists in ``__all__`` is an attribute of the package."""
    assert [name for name in iiwa_mj.__all__ if not hasattr(iiwa_mj, name)] == []
