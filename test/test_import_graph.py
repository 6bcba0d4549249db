"""The package's import graph: no circles, a ROS-free core, an optimizer of pure maths.

The rule. A node is a module of ``tmd_torque`` (a package is its ``__init__``). There is an
edge a -> b when a's source, read with Python's ``ast``, imports b: ``import tmd_torque.b``,
``from tmd_torque.b import x`` (edge to the module ``tmd_torque.b.x`` when that is a module,
else to ``tmd_torque.b``) and relative imports alike, at module level AND inside functions (a
lazy import is still a dependency: it is how a circle hides); imports under
``if TYPE_CHECKING:`` do not count. The graph must have no directed cycle (no strongly
connected component of more than one module).

Besides: no module outside ``tmd_torque/ros`` (the core) imports rclpy, a ROS package or
``tmd_torque.ros``; ``tmd_torque.optimizer`` (but its command line, ``optimizer.cli``) imports
nothing of the project outside ``optimizer``; ``optimizer.kernels``, ``parallel``, ``atomic`` and
``seeding`` import nothing of it at all;
``perception`` imports nothing of ``data``, ``torques``, ``sim`` or ``network``, and ``torques``
nothing of ``data``.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: top-level names of ROS 2 Python packages the core must not import
ROS_PREFIXES = ("rclpy", "rosidl", "rosbag2", "ament_index", "launch", "builtin_interfaces",
                "tf2", "message_filters", "rcl_interfaces", "lifecycle_msgs")


def _is_type_checking(test: ast.expr) -> bool:
    return ((isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
            or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def module_files(root: Path, package: str = "tmd_torque") -> dict[str, Path]:
    """module name -> source file of every module under root/package."""
    out = {}
    for p in sorted((root / package).rglob("*.py")):
        parts = list(p.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def imports_of(module: str, path: Path, package: str = "tmd_torque") -> list[tuple[str, int]]:
    """(imported absolute module name, line) of every import in the file (the module rule),
    intra-package and external alike; ``from p import x`` gives ``p.x``."""
    is_pkg = path.name == "__init__.py"
    found: list[tuple[str, int]] = []

    class Visitor(ast.NodeVisitor):
        def visit_If(self, node: ast.If) -> None:
            if _is_type_checking(node.test):
                for child in node.orelse:
                    self.visit(child)
                return
            self.generic_visit(node)

        def visit_Import(self, node: ast.Import) -> None:
            found.extend((a.name, node.lineno) for a in node.names)

        def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
            if node.level:
                base = module.split(".") if is_pkg else module.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.extend((f"{name}.{a.name}", node.lineno) for a in node.names)

    Visitor().visit(ast.parse(path.read_text(), str(path)))
    return found


def import_graph(root: Path, package: str = "tmd_torque") -> dict[str, dict[str, int]]:
    """module -> {imported module of the package: line} (the module docstring's rule)."""
    files = module_files(root, package)

    def resolve(name: str) -> str | None:
        while name and name not in files:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, dict[str, int]] = {}
    for mod, path in files.items():
        edges = graph.setdefault(mod, {})
        for name, line in imports_of(mod, path, package):
            if name == package or name.startswith(package + "."):
                target = resolve(name)
                if target is not None and target != mod:
                    edges.setdefault(target, line)
    return graph


def cycles(graph: dict[str, dict[str, int]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[frozenset[str]] = []
    counter = 0
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(graph.get(start, ())))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(graph.get(w, ()))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(frozenset(comp))
    return out


def _describe(graph, comp) -> str:
    return "; ".join(f"{a} -> {b} (line {graph[a][b]})" for a in sorted(comp)
                     for b in sorted(graph[a]) if b in comp)


def test_the_rule_finds_circles_module_level_and_lazy(tmp_path):
    """The checker itself on a made-up package: a lazy circle, a relative one, a clean pair."""
    pkg = tmp_path / "tmd_torque"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from tmd_torque import b\n")
    (pkg / "b.py").write_text("import tmd_torque.a\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "c.py").write_text("from .d import x\n")
    (pkg / "sub" / "d.py").write_text("from . import c\nx = 1\n")
    (pkg / "e.py").write_text("from typing import TYPE_CHECKING\nimport tmd_torque.a\n"
                              "if TYPE_CHECKING:\n    from tmd_torque import f\n")
    (pkg / "f.py").write_text("import tmd_torque.e\n")  # only a TYPE_CHECKING edge back
    found = set(cycles(import_graph(tmp_path)))
    assert found == {frozenset({"tmd_torque.a", "tmd_torque.b"}),
                     frozenset({"tmd_torque.sub.c", "tmd_torque.sub.d"})}


def test_the_package_import_graph_has_no_circles():
    graph = import_graph(ROOT)
    assert len(graph) > 80 and "tmd_torque.optimizer.solver" in graph
    found = cycles(graph)
    assert not found, "import circles: " + " | ".join(_describe(graph, c) for c in found)


def test_the_core_never_imports_ros():
    files = module_files(ROOT)
    bad = []
    for mod, path in files.items():
        if mod == "tmd_torque.ros" or mod.startswith("tmd_torque.ros."):
            continue
        for name, line in imports_of(mod, path):
            top = name.split(".")[0]
            if (top.startswith(ROS_PREFIXES) or top.endswith("_msgs")
                    or name == "tmd_torque.ros" or name.startswith("tmd_torque.ros.")):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    assert not bad, "\n".join(bad)


def test_layers_of_the_core():
    graph = import_graph(ROOT)

    def under(mod: str, pkg: str) -> bool:
        return mod == f"tmd_torque.{pkg}" or mod.startswith(f"tmd_torque.{pkg}.")

    bad = []
    for mod, edges in graph.items():
        for target, line in edges.items():
            if (under(mod, "optimizer") and mod != "tmd_torque.optimizer.cli"
                    and not under(target, "optimizer")):
                bad.append(f"{mod}:{line} -> {target} (the optimizer is maths on a GraspProblem)")
            # the package root itself (``import tmd_torque``, e.g. to ship it to Ray workers)
            # is allowed while it imports nothing
            if mod in ("tmd_torque.optimizer.kernels", "tmd_torque.parallel", "tmd_torque.atomic",
                       "tmd_torque.seeding") and not (target == "tmd_torque"
                                                      and not graph["tmd_torque"]):
                bad.append(f"{mod}:{line} -> {target} (it imports nothing of the project)")
            if under(mod, "perception") and any(under(target, p) for p in (
                    "data", "torques", "sim", "network")):
                bad.append(f"{mod}:{line} -> {target} (perception sits below them)")
            if under(mod, "torques") and under(target, "data"):
                bad.append(f"{mod}:{line} -> {target} (torques sits below data)")
    assert not bad, "\n".join(bad)
