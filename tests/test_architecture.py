"""The layout of the code as docs/architecture.md draws it, checked on the source's syntax trees.

Every import counts, at module level or inside a function: the layers of the leaderboard
import downwards only, the packages import one way, nothing forms a cycle, no module reaches
for another's private names, and the modules stay few and short.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("spin_envs", "spin_policies", "mappo_training", "leaderboard")

#: The leaderboard's layers, lowest first; a layer may import its own and the layers below it.
LAYERS: tuple[frozenset[str], ...] = (
    frozenset({"foundation"}),
    frozenset({"sandbox"}),
    frozenset({"evaluation", "storage"}),
    frozenset({"execution", "reports"}),
    frozenset({"studies"}),
    frozenset({"cli"}),
)
#: Top-level modules below every layer (they import no other leaderboard module).
FOUNDATION = frozenset({"stats", "methods", "argtypes"})
#: Top-level modules of the public API, which only the package itself and its entry import.
PUBLIC = frozenset({"__init__", "evaluate", "__main__"})
#: Which project packages each package may import.
PACKAGE_IMPORTS = {
    "spin_envs": {"spin_envs"},
    "spin_policies": {"spin_envs", "spin_policies"},
    "mappo_training": {"spin_envs", "spin_policies", "mappo_training"},
    "leaderboard": set(PACKAGES),
}
MAX_LINES = 450
MAX_TOP_LEVEL = 8
MAX_PER_PACKAGE = 12
MIN_SUB_PACKAGES = 4
#: The method names that only the registry (leaderboard/methods.py) may compare.
METHOD_NAMES = frozenset({"spin", "apf", "cbba", "cbba_local", "lloyd", "random", "mappo"})


@dataclass(frozen=True)
class Module:
    name: str
    path: Path
    tree: ast.Module

    @property
    def is_package(self) -> bool:
        return self.path.name == "__init__.py"


@cache
def modules() -> dict[str, Module]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            name = ".".join(parts)
            out[name] = Module(name, path, ast.parse(path.read_text(encoding="utf-8"), str(path)))
    return out


def _absolute(module: Module, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.name.split(".")
    if not module.is_package:
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(module: Module) -> Iterator[tuple[str, str | None, int]]:
    """``(target module, imported name or None, line)`` of every project import in ``module``, any depth."""
    known = modules()
    for node in ast.walk(module.tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in PACKAGES:
                    yield alias.name, None, node.lineno
        elif isinstance(node, ast.ImportFrom):
            target = _absolute(module, node)
            if target.split(".")[0] not in PACKAGES:
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in known:  # ``from package import module``
                    yield sub, None, node.lineno
                else:
                    yield target, alias.name, node.lineno


def edges() -> dict[str, set[str]]:
    known = modules()
    return {
        name: {t for t, _, _ in imports(m) if t in known and t != name}
        for name, m in known.items()  # a module that imports itself is no cycle
    }


def layer_of(name: str) -> str | None:
    """The leaderboard layer of module ``name`` (``None`` for the public API)."""
    parts = name.split(".")
    if len(parts) == 1 or (len(parts) == 2 and parts[1] in PUBLIC):
        return None
    if len(parts) == 2 and parts[1] in FOUNDATION:
        return "foundation"
    return parts[1]


def rank(layer: str) -> int:
    return next(i for i, layers in enumerate(LAYERS) if layer in layers)


def test_every_leaderboard_module_is_in_a_layer() -> None:
    for name in modules():
        if not name.startswith("leaderboard"):
            continue
        layer = layer_of(name)
        if layer is not None:
            assert any(layer in layers for layers in LAYERS), f"{name} is in no layer of docs/architecture.md"


def test_leaderboard_layers_import_downwards_only() -> None:
    wrong = []
    for name, targets in edges().items():
        if not name.startswith("leaderboard.") or layer_of(name) is None:
            continue
        here = layer_of(name)
        assert here is not None
        for target in targets:
            if not target.startswith("leaderboard"):
                continue
            there = layer_of(target)
            if there is None:
                wrong.append(f"{name} imports the public {target}")
            elif there != here and (rank(there) >= rank(here) or here == "foundation"):
                wrong.append(f"{name} ({here}) imports {target} ({there})")
    assert not wrong, "imports against the layers:\n" + "\n".join(sorted(wrong))


def test_only_the_package_and_its_entry_import_the_public_modules() -> None:
    allowed = {"leaderboard": {"leaderboard.evaluate"}, "leaderboard.__main__": {"leaderboard.cli"}}
    for name in ("leaderboard", "leaderboard.__main__"):
        assert edges()[name] <= allowed[name] | {"leaderboard.cli"}, name
    assert edges()["leaderboard.evaluate"] <= {"leaderboard.evaluation.evaluate"}


def test_packages_import_one_way() -> None:
    wrong = [
        f"{name} imports {target}"
        for name, targets in edges().items()
        for target in targets
        if target.split(".")[0] not in PACKAGE_IMPORTS[name.split(".")[0]]
    ]
    assert not wrong, "\n".join(sorted(wrong))


def test_no_import_cycles() -> None:
    graph = edges()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(node: str) -> None:  # Tarjan's strongly connected components
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph[node]):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    assert not cycles, f"import cycles: {cycles}"


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def test_no_private_name_crosses_a_module() -> None:
    wrong = []
    known = modules()
    for name, module in known.items():
        bound: dict[str, str] = {}  # local name -> the project module it is bound to
        for target, imported, line in imports(module):
            if any(_private(part) for part in target.split(".")):
                wrong.append(f"{name}:{line} imports the private module {target}")
            if imported is not None and _private(imported):
                wrong.append(f"{name}:{line} imports {target}.{imported}")
        for node in ast.walk(module.tree):
            if isinstance(node, ast.ImportFrom):
                target = _absolute(module, node)
                for alias in node.names:
                    if f"{target}.{alias.name}" in known:
                        bound[alias.asname or alias.name] = f"{target}.{alias.name}"
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.asname and alias.name in known:
                        bound[alias.asname] = alias.name
        for node in ast.walk(module.tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in bound
                and bound[node.value.id] != name
                and _private(node.attr)
            ):
                wrong.append(f"{name}:{node.lineno} reads {bound[node.value.id]}.{node.attr}")
    assert not wrong, "\n".join(sorted(wrong))


def test_modules_stay_short() -> None:
    long = {
        m.name: n for m in modules().values() if (n := len(m.path.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def _counted(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.glob("*.py") if p.name not in ("__init__.py", "__main__.py"))


def test_the_leaderboard_is_a_few_rooms_of_a_few_modules() -> None:
    top = ROOT / "leaderboard"
    assert len(_counted(top)) <= MAX_TOP_LEVEL, _counted(top)
    packages = sorted(p for p in top.iterdir() if (p / "__init__.py").is_file())
    assert len(packages) >= MIN_SUB_PACKAGES, [p.name for p in packages]
    for package in packages:
        assert len(_counted(package)) <= MAX_PER_PACKAGE, (package.name, _counted(package))
        assert not [p for p in package.iterdir() if (p / "__init__.py").is_file()], f"{package.name} nests packages"
        doc = ast.get_docstring(modules()[f"leaderboard.{package.name}"].tree) or ""
        assert "May import" in doc, f"leaderboard/{package.name}/__init__.py does not say what it may import"


def _method_literals(node: ast.expr) -> set[str]:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return {node.value} & METHOD_NAMES
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return set().union(*(_method_literals(e) for e in node.elts)) if node.elts else set()
    return set()


def test_method_names_are_compared_only_in_the_registry() -> None:
    wrong = []
    for name, module in modules().items():
        if not name.startswith("leaderboard") or name == "leaderboard.methods":
            continue
        for node in ast.walk(module.tree):
            if isinstance(node, ast.Compare):
                found = set().union(*(_method_literals(e) for e in [node.left, *node.comparators]))
                if found:
                    wrong.append(f"{name}:{node.lineno} compares with {sorted(found)}")
    assert not wrong, "special-case a method in leaderboard/methods.py instead:\n" + "\n".join(wrong)


def test_one_table_of_subcommands() -> None:
    from leaderboard.cli import COMMANDS, build_parser
    from leaderboard.cli.base import SubCommand

    parser = build_parser()
    choices = next(a for a in parser._actions if a.dest == "study").choices
    assert choices is not None and list(choices) == list(COMMANDS)
    per_module: dict[str, list[str]] = {}
    for command in COMMANDS.values():
        assert isinstance(command, SubCommand)
        per_module.setdefault(type(command).__module__, []).append(command.name)
    # One module per subcommand, but for the paper's sweeps, which share one study.
    paper = per_module.pop("leaderboard.cli.paper")
    assert sorted(paper) == ["diagnostics", "robustness", "run", "stress"], paper
    assert all(len(names) == 1 for names in per_module.values()), per_module
    per_module["leaderboard.cli.paper"] = paper
    modules_here = {f"leaderboard.cli.{p.removesuffix('.py')}" for p in _counted(ROOT / "leaderboard" / "cli")}
    assert set(per_module) == modules_here - {"leaderboard.cli.base"}


@pytest.mark.parametrize("package", ["spin_envs", "spin_policies", "leaderboard"])
def test_library_code_sets_no_torch_threads(package: str) -> None:
    calls = [
        f"{m.name}:{node.lineno}"
        for m in modules().values()
        if m.name.split(".")[0] == package
        for node in ast.walk(m.tree)
        if isinstance(node, ast.Attribute)
        and node.attr == "set_num_threads"
        and not (isinstance(node.value, ast.Name) and node.value.id == "numba")
    ]
    # The leaderboard's own worker processes choose their threads (leaderboard.execution.workers).
    assert set(calls) <= {c for c in calls if c.startswith("leaderboard.execution.workers:")}, calls


def test_mappo_training_sets_torch_threads_only_in_its_command_and_workers() -> None:
    calls = {
        m.name
        for m in modules().values()
        if m.name.startswith("mappo_training")
        for node in ast.walk(m.tree)
        if isinstance(node, ast.Attribute) and node.attr == "set_num_threads"
    }
    assert calls <= {"mappo_training.cli", "mappo_training.distributed"}, calls


def test_numba_threads_are_set_only_around_a_worlds_own_calls() -> None:
    calls = {
        m.name
        for m in modules().values()
        for node in ast.walk(m.tree)
        if isinstance(node, ast.Attribute)
        and node.attr == "set_num_threads"
        and isinstance(node.value, ast.Name)
        and node.value.id == "numba"
    }
    # spin_envs.kernels.parallel.using_threads sets them and restores what was before.
    assert calls == {"spin_envs.kernels.parallel"}, calls
