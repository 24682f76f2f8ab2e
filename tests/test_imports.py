"""The package's imports run one way: no module imports, even inside a function, one that
(directly or through others) imports it back."""

import ast
from pathlib import Path

import repro

ROOT = Path(repro.__file__).parent


def _modules() -> dict[str, Path]:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT).with_suffix("").parts
        name = ".".join(("repro",) + parts).removesuffix(".__init__")
        out[name] = f
    return out


def import_graph() -> dict[str, set[str]]:
    """module -> the repro modules it imports anywhere in its text (``from repro import x`` counts
    as importing ``repro.x`` when x is a module)."""
    mods = _modules()
    graph = {}
    for name, f in mods.items():
        deps = set()
        for n in ast.walk(ast.parse(f.read_text())):
            if isinstance(n, ast.ImportFrom) and n.module and n.module.split(".")[0] == "repro" and n.level == 0:
                deps.add(n.module)
                deps.update(f"{n.module}.{a.name}" for a in n.names if f"{n.module}.{a.name}" in mods)
            elif isinstance(n, ast.Import):
                deps.update(a.name for a in n.names if a.name.split(".")[0] == "repro")
        # a package's __init__ is imported with any of its modules: not a dependency of its own modules
        graph[name] = {d for d in deps if d in mods and d != name and d != "repro"}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of nodes (first = last), or None."""
    state = {}

    def visit(u, path):
        state[u] = 1
        for v in sorted(graph.get(u, ())):
            if state.get(v) == 1:
                return path[path.index(v):] + [v]
            if v not in state:
                found = visit(v, path + [v])
                if found:
                    return found
        state[u] = 2
        return None

    for u in sorted(graph):
        if u not in state:
            found = visit(u, [u])
            if found:
                return found
    return None


def test_find_cycle_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_the_package_has_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, " -> ".join(cycle)


def test_the_layers_below_the_network_know_no_network():
    """placement and the kernels do not import the surrogate package (the network greedy is passed
    to repro.placement.place as a method), and the network's inference not its training."""
    g = import_graph()
    for low in ("repro.placement", "repro.coverage", "repro.visibility", "repro.environments"):
        assert not any(d.startswith("repro.surrogate") for d in g[low]), (low, g[low])
    assert not any(d in ("repro.surrogate.train", "repro.surrogate.data", "repro.study") for d in g["repro.surrogate.infer"])
    assert "repro.surrogate.train" not in g["repro.surrogate.greedy"]
    assert "repro.study" not in g["repro.surrogate.data"]
