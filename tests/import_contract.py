"""The import contract of a package, checked by reading (never importing) its source files.

Used by ``tests/test_project.py`` on ``stlgan/`` itself, and on small synthetic trees to show
that each rule fails when it is broken. Every ``import`` statement counts: at module level, inside
functions, and under ``if TYPE_CHECKING:``.

The rules:

1. **Layers point down.** Each module belongs to a *unit* (a top-level module or subpackage:
   ``stlgan.envs``, ``stlgan.runs``); each unit sits in one layer. A module may import modules of
   its own layer or of a lower one, never of a higher one (type-only imports included: types
   point down too). A unit missing from the layer table is an error, so a new package has to be
   placed.
2. **No cycle between units**, and **no cycle between the modules** of the tree. Imports under
   ``if TYPE_CHECKING:`` do not run, so they are left out of both graphs.
3. **Function-local imports only to defer a heavy dependency.** In the library (every unit but
   those named ``lazy_units``, i.e. the CLI, whose start-up is its own business), an import inside
   a function must bring in a heavy dependency (``heavy``: torch and the optional extras) that the
   module does not already load at import time, directly or through the modules it imports; and
   it carries a comment (on its line or the line above) that says why. An stlgan module counts
   as heavy when importing it loads a heavy dependency. Anything else belongs at the top of the
   file, where a reader looks for a module's dependencies.
"""

from __future__ import annotations

import ast
import io
import tokenize
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class Import:
    """One imported module, as written in one file.

    Attributes:
        source: the importing module (``stlgan.envs.rollout``).
        target: the imported module, resolved to a module of the tree where it is one
            (``from stlgan.envs import mujoco_expert`` → ``stlgan.envs.mujoco_expert``), else the
            dotted name as written (``torch.nn``).
        line: the line of the statement.
        local: inside a function (or a method).
        type_only: under ``if TYPE_CHECKING:``.
        commented: a comment on the statement's first line or on the line above it.
    """

    source: str
    target: str
    line: int
    local: bool
    type_only: bool
    commented: bool


@dataclass
class Tree:
    """The modules of one package tree and their imports."""

    package: str
    files: dict[str, Path] = field(default_factory=dict)
    imports: list[Import] = field(default_factory=list)

    def unit(self, module: str) -> str:
        """``stlgan.envs.rollout`` → ``envs``; the package's own ``__init__`` → the package name."""
        parts = module.split(".")
        return parts[1] if len(parts) > 1 else parts[0]


def _module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _walk(node: ast.AST, local: bool, type_only: bool) -> Iterable[tuple[ast.stmt, bool, bool]]:
    """Every import statement under ``node`` with whether it is function-local / type-only."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child, local, type_only
        elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            yield from _walk(child, True, type_only)
        elif isinstance(child, ast.If) and _is_type_checking(child.test):
            for stmt in child.body:
                yield from _walk(ast.Module(body=[stmt], type_ignores=[]), local, True)
            for stmt in child.orelse:
                yield from _walk(ast.Module(body=[stmt], type_ignores=[]), local, type_only)
        else:
            yield from _walk(child, local, type_only)


def read_tree(root: Path) -> Tree:
    """Parse every ``.py`` file under ``root`` (a package folder) and collect its imports."""
    tree = Tree(root.name)
    for path in sorted(root.rglob("*.py")):
        if "__pycache__" not in path.parts:
            tree.files[_module_name(root, path)] = path
    for module, path in tree.files.items():
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
        comments = _comment_lines(text)
        is_package = path.name == "__init__.py"
        found = list(_walk(ast.parse(text, str(path)), False, False))
        import_lines = {
            n for stmt, _, _ in found for n in range(stmt.lineno, (stmt.end_lineno or stmt.lineno) + 1)
        }
        for stmt, local, type_only in found:
            commented = _commented(comments, lines, import_lines, stmt)
            for target in _targets(stmt, module, is_package, tree.files):
                tree.imports.append(Import(module, target, stmt.lineno, local, type_only, commented))
    return tree


def _comment_lines(text: str) -> set[int]:
    """The lines holding a comment (read with :mod:`tokenize`, so a ``#`` in a string is none)."""
    tokens = tokenize.generate_tokens(io.StringIO(text).readline)
    return {tok.start[0] for tok in tokens if tok.type == tokenize.COMMENT}


def _commented(comments: set[int], lines: Sequence[str], import_lines: set[int], stmt: ast.stmt) -> bool:
    """A comment on the statement, or heading the block of imports (blank lines included) it
    belongs to: one comment serves a block."""
    line = stmt.lineno
    if any(n in comments for n in range(line, (stmt.end_lineno or line) + 1)):
        return True
    line -= 1
    while line >= 1 and (line in import_lines or not lines[line - 1].strip()):
        if line in comments:
            return True
        line -= 1
    return line in comments


def _targets(stmt: ast.stmt, module: str, is_package: bool, modules: Mapping[str, Path]) -> list[str]:
    if isinstance(stmt, ast.Import):
        return [alias.name for alias in stmt.names]
    assert isinstance(stmt, ast.ImportFrom)
    if stmt.level:
        base = module.split(".")
        base = base[: len(base) - stmt.level + (1 if is_package else 0)]
        name = ".".join([*base, stmt.module] if stmt.module else base)
    else:
        name = stmt.module or ""
    submodules = [f"{name}.{alias.name}" for alias in stmt.names if f"{name}.{alias.name}" in modules]
    named = len(submodules) < len(stmt.names)
    return [*submodules, *([name] if named else [])]


def _internal(tree: Tree, target: str) -> str | None:
    """The module of the tree that ``target`` names (a dotted name below a module counts as it)."""
    name = target
    while name:
        if name in tree.files:
            return name
        name = name.rpartition(".")[0]
    return None


def _parents(module: str) -> list[str]:
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def find_cycle(graph: Mapping[str, Iterable[str]]) -> list[str] | None:
    """A cycle ``[a, b, ..., a]`` of a directed graph, or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    for start in sorted(graph):
        if state.get(start):
            continue
        path = [start]
        stack = [iter(sorted(graph.get(start, ())))]
        state[start] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(graph.get(nxt, ()))))
    return None


def check(
    root: Path,
    layers: Sequence[Sequence[str]],
    *,
    heavy: Iterable[str] = (),
    lazy_units: Iterable[str] = (),
) -> list[str]:
    """Every breach of the contract in the package at ``root``, one line each (empty: none).

    Args:
        root: the package folder (``.../stlgan``).
        layers: the units of each layer, lowest first; the package's ``__init__`` is the unit
            named like the package.
        heavy: the heavy dependencies a function may import lazily: top-level names of
            distributions (``torch``), or modules of the tree (``stlgan.formula._stl_tables``: a
            generated module that may be missing).
        lazy_units: units exempt from rule 3 (their imports are deferred for their own reasons).
    """
    tree = read_tree(root)
    level = {unit: i for i, units in enumerate(layers) for unit in units}
    heavy, lazy_units = frozenset(heavy), frozenset(lazy_units)
    problems: list[str] = []

    for unit in sorted({tree.unit(m) for m in tree.files} - set(level)):
        problems.append(f"unit {unit!r} is in no layer: place it in the layer table")

    module_graph: dict[str, set[str]] = {m: set() for m in tree.files}
    unit_graph: dict[str, set[str]] = {}
    loads: dict[str, set[str]] = {m: set() for m in tree.files}  # module-level, run at import time
    for imp in tree.imports:
        where = f"{tree.files[imp.source].relative_to(root.parent)}:{imp.line}"
        target = _internal(tree, imp.target)
        if target is None:
            if not imp.local and not imp.type_only:
                loads[imp.source].add(imp.target)
            continue
        src_unit, dst_unit = tree.unit(imp.source), tree.unit(target)
        if src_unit in level and dst_unit in level and level[dst_unit] > level[src_unit]:
            problems.append(
                f"{where}: {imp.source} ({src_unit}) imports {target} from the higher layer {dst_unit}"
            )
        if imp.type_only:
            continue
        if target != imp.source:
            module_graph[imp.source].add(target)
        if src_unit != dst_unit:
            unit_graph.setdefault(src_unit, set()).add(dst_unit)
        if not imp.local:
            loads[imp.source].add(target)

    cycle = find_cycle(unit_graph)
    if cycle:
        problems.append("import cycle between packages: " + " -> ".join(cycle))
    cycle = find_cycle(module_graph)
    if cycle:
        problems.append("import cycle between modules: " + " -> ".join(cycle))

    def heavy_loads(module: str) -> frozenset[str]:
        """The heavy dependencies that importing ``module`` loads (its parents' ``__init__`` too)."""
        seen, todo, found = set(), [module, *_parents(module)], set()
        while todo:
            name = todo.pop()
            if name in seen:
                continue
            seen.add(name)
            if name in heavy:  # a module of the tree named heavy (optional, or costly to load)
                found.add(name)
            if name not in tree.files:
                if name.split(".")[0] in heavy:
                    found.add(name.split(".")[0])
                continue
            for dep in loads[name]:
                todo.extend([dep, *(_parents(dep) if dep in tree.files else [])])
        return frozenset(found)

    for imp in tree.imports:
        if not imp.local or tree.unit(imp.source) in lazy_units:
            continue
        where = f"{tree.files[imp.source].relative_to(root.parent)}:{imp.line}"
        target = _internal(tree, imp.target) or imp.target
        deferred = heavy_loads(target) - heavy_loads(imp.source)
        if not deferred:
            problems.append(
                f"{where}: function-local import of {target}, which defers no heavy dependency "
                f"({imp.source} loads it anyway, or it is light): import it at the top of the file"
            )
        elif not imp.commented:
            problems.append(
                f"{where}: function-local import of {target} (defers {', '.join(sorted(deferred))}) "
                "needs a short comment saying why"
            )
    return problems
