"""The package's architecture: imports flow one way, from each layer to the
layers below it (the import-linter contract in pyproject.toml), and no two
modules import each other, directly or through others."""

import os
import sys

import grimp

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_each_layer_imports_only_the_layers_below_it():
    from importlinter.cli import lint_imports

    status = lint_imports(config_filename=os.path.join(REPO, "pyproject.toml"), no_cache=True)
    assert status == 0, "an import-linter contract is broken: run `lint-imports` for the arrows that break it"


def _cycles(graph) -> list:
    """The strongly connected components of more than one module (Tarjan)."""
    modules = [m for m in graph.modules if not graph.find_children(m)]  # modules, not packages
    edges = {m: [t for t in graph.find_modules_directly_imported_by(m) if t in modules] for m in modules}
    index, low, stack, on, out = {}, {}, [], set(), []
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for m in modules:
        if m not in index:
            visit(m)
    return out


def test_the_import_graph_has_no_cycle():
    graph = grimp.build_graph("jaxgran")
    assert _cycles(graph) == []


def test_a_cycle_is_found():
    """The cycle check itself: two modules importing each other are one cycle."""
    class Graph:
        modules = {"p.a", "p.b", "p.c"}

        @staticmethod
        def find_children(m):
            return set()

        @staticmethod
        def find_modules_directly_imported_by(m):
            return {"p.a": {"p.b"}, "p.b": {"p.a"}, "p.c": {"p.a"}}[m]

    assert _cycles(Graph) == [["p.a", "p.b"]]
