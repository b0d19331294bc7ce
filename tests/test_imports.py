"""The installed package's import graph: the core never imports adapters/, and no module imports itself
through others.

The graph is built from the package as Python imports it: each package pyproject.toml declares, imported,
and pkgutil over its __path__, so demcross.adapters, which pyproject maps to ./adapters, is in it as it is
in an installed copy (an editable install's finder hides the mapping from a walk of demcross/ alone). Every import counts, at module
level or inside a function, except those under `if TYPE_CHECKING:` (never executed).
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import pkgutil
import tomllib
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

import demcross

ADAPTERS = "demcross.adapters"
PYPROJECT = Path(__file__).resolve().parent.parent / "pyproject.toml"


def package_modules() -> dict[str, Path]:
    """Every module of the installed package (name -> source file)."""
    declared = tomllib.loads(PYPROJECT.read_text())["tool"]["setuptools"]["packages"]
    found = {}
    for name in declared:
        package = importlib.import_module(name)
        found[name] = Path(package.__file__)
        for info in pkgutil.walk_packages(package.__path__, name + "."):
            spec = importlib.util.find_spec(info.name)
            if spec is not None and spec.origin and spec.origin.endswith(".py"):
                found[info.name] = Path(spec.origin)
    return found


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imported_names(module: str, path: Path, is_package: bool) -> set[str]:
    """The absolute names a module imports (`from X import Y` counts X.Y as well as X: Y may be a module)."""
    tree = ast.parse(path.read_text(), str(path))
    skipped = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and _is_type_checking(node.test)
               for child in node.body for n in ast.walk(child)}
    package = module if is_package else module.rpartition(".")[0]
    names = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module
            names.add(source)
            names.update(f"{source}.{alias.name}" for alias in node.names)
    return names


def import_graph() -> dict[str, set[str]]:
    """module -> the package's modules it imports."""
    modules = package_modules()
    graph = {}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        graph[name] = {target for target in imported_names(name, path, is_package)
                       if target in modules and target != name}
    return graph


def test_the_graph_sees_the_adapters_where_pyproject_puts_them():
    graph = import_graph()
    assert {"demcross.adapters.reference", "demcross.adapters.yade", "demcross.runner", "demcross.engine",
            "demcross.validation.compare", "demcross.templates.driver_files"} <= set(graph)
    # an edge the graph must see, or it sees nothing: an adapter importing the interface
    assert "demcross.engine" in graph["demcross.adapters.base"]
    assert importlib.import_module(ADAPTERS).__path__[0] != str(Path(demcross.__file__).parent / "adapters")


def test_the_core_never_imports_an_adapter():
    graph = import_graph()
    offending = sorted(f"{source} imports {target}" for source, targets in graph.items()
                       if not source.startswith(ADAPTERS) for target in targets
                       if target == ADAPTERS or target.startswith(ADAPTERS + "."))
    assert not offending, "the core must find adapters through demcross.registry:\n" + "\n".join(offending)


def circles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iteratively)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(component)
    return found


def test_no_import_circles():
    graph = import_graph()
    found = circles(graph)
    assert not found, "import circles: " + "; ".join(" <-> ".join(sorted(c)) for c in found)
    tuple(TopologicalSorter(graph).static_order())  # graphlib agrees: the package is a hierarchy


def test_a_circle_or_an_adapter_import_would_be_seen(tmp_path):
    """The checks above can fail: the same walk over a made-up package finds both."""
    graph = {"demcross.runner": {"demcross.adapters.yade"}, "demcross.a": {"demcross.b"},
             "demcross.b": {"demcross.c"}, "demcross.c": {"demcross.a", "demcross.d"}, "demcross.d": set()}
    assert circles(graph) == [{"demcross.a", "demcross.b", "demcross.c"}]
    try:
        tuple(TopologicalSorter(graph).static_order())
    except CycleError:
        pass
    else:
        raise AssertionError("graphlib did not see a circle")
    source = tmp_path / "m.py"
    source.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .adapters import base\n"
                      "def f():\n    from .adapters.yade import YadeAdapter\n")
    assert imported_names("demcross.m", source, False) == {"demcross.adapters.yade",
                                                            "demcross.adapters.yade.YadeAdapter", "typing",
                                                            "typing.TYPE_CHECKING"}


def test_adapters_are_found_by_entry_point_and_a_registered_one_by_name(monkeypatch):
    from demcross import registry

    assert registry.engine_names()[0] == "reference"
    assert {"reference", "liggghts", "yade", "esys"} <= set(registry.engine_names())
    assert type(registry.get_adapter("yade")).__module__ == "demcross.adapters.yade"
    monkeypatch.setattr(registry, "_registered", {"toy": lambda: "the toy adapter"})
    assert "toy" in registry.engine_names() and registry.get_adapter("toy") == "the toy adapter"


def test_an_install_without_entry_points_says_to_reinstall(monkeypatch):
    import pytest

    from demcross import registry
    from demcross.errors import InputError

    monkeypatch.setattr(registry, "_installed", lambda: {})
    with pytest.raises(InputError, match="no engine is registered.*install it again"):
        registry.get_adapter("reference")
