"""The package's layout shows its layers, and imports run one way.

Layers, lowest first: base (errors, checks, files, progress), engine (viewsheds, the objective),
geodata (metres, real cities in, masks and sensor files, georeferenced files out), maps (the
paper's sampled maps), placement (the problem, its methods, the theory), learned (the network's
gain), city (the Python API for real cities, tiles), analyses (the reports), interfaces (the
command tree). No module imports one of a higher layer, even inside a function; no cycle between
files or between folders; a module name is used once; no private name is imported across modules;
imports of the package sit at the top of a module, except those of the learned gain's torch
modules (``import torch`` takes 2.5 s here, measured: a command that needs no network does not pay
it)."""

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


LAYERS = ["base", "engine", "geodata", "maps", "placement", "learned", "city", "analyses", "interfaces"]
#: the modules that import torch: imported inside the functions that need a network
TORCH_MODULES = {"repro.learned.infer", "repro.learned.model", "repro.learned.train", "repro.learned.timing",
                 "repro.learned.net_greedy", "repro.learned"}


def layer_of(module: str) -> int:
    parts = module.split(".")
    if len(parts) == 1:
        return len(LAYERS)  # the package itself: above every layer (its lazy API)
    if parts[1] == "__main__":
        return len(LAYERS)
    assert parts[1] in LAYERS, f"{module} is in no layer folder"
    return LAYERS.index(parts[1])


def _imports(f: Path):
    for n in ast.walk(ast.parse(f.read_text())):
        if isinstance(n, ast.ImportFrom) and n.module and n.module.split(".")[0] == "repro" and n.level == 0:
            yield n


def test_every_module_sits_in_a_layer_and_imports_none_above_it():
    g = import_graph()
    up = [(m, d) for m, deps in g.items() for d in deps if layer_of(d) > layer_of(m)]
    assert not up, up
    assert layer_of("repro.interfaces.cli") > layer_of("repro.city.design") > layer_of("repro.placement.problem")


def test_no_cycle_between_folders():
    folders = {}
    for m, deps in import_graph().items():
        a = ".".join(m.split(".")[:2])
        for d in deps:
            b = ".".join(d.split(".")[:2])
            if a != b:
                folders.setdefault(a, set()).add(b)
    cycle = find_cycle(folders)
    assert cycle is None, " -> ".join(cycle)


def test_a_cycle_between_folders_is_found():
    assert find_cycle({"repro.a": {"repro.b"}, "repro.b": {"repro.a"}}) == ["repro.a", "repro.b", "repro.a"]
    assert layer_of("repro.base.errors") < layer_of("repro.engine.viewsheds")


def test_module_names_are_used_once():
    names = [f.stem for f in ROOT.rglob("*.py") if f.name != "__init__.py"]
    twice = sorted({n for n in names if names.count(n) > 1})
    assert not twice, twice
    folders = {f.name for f in ROOT.iterdir() if f.is_dir() and f.name != "__pycache__"}
    assert not folders & set(names), folders & set(names)


def test_no_private_name_is_imported_across_modules():
    found = []
    for name, f in _modules().items():
        for n in _imports(f):
            found += [(name, n.module, a.name) for a in n.names if a.name.startswith("_") and n.module != name]
    assert not found, found


def test_imports_sit_at_the_top_but_torch():
    inner = []
    for name, f in _modules().items():
        for n in _imports(f):
            if n.col_offset > 0 and n.module not in TORCH_MODULES:
                inner.append((name, n.module, n.lineno))
    assert not inner, inner


def test_every_module_is_imported_by_something():
    """No unused module: each is imported by another module, or is an entry point (the command
    tree, ``python -m repro``, a report's module or another its notebook imports) or a package."""
    import json
    import re

    from repro.analyses import REGISTRY

    g = import_graph()
    used = set().union(*g.values())
    entry = {"repro.interfaces.cli", "repro.__main__"} | {f"repro.analyses.{name}" for name in REGISTRY}
    for name in REGISTRY:  # what each notebook imports: `from repro.analyses import study_claims as C`
        nb = json.loads((ROOT.parents[1] / "notebooks" / f"{name}.ipynb").read_text())
        code = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
        for pkg, names in re.findall(r"^from (repro[\w.]*) import ([\w, ]+)", code, re.M):
            entry |= {f"{pkg}.{n.split(' as ')[0].strip()}" for n in names.split(",")} | {pkg}
    unused = sorted(m for m, f in _modules().items() if m not in used and m not in entry and f.name != "__init__.py")
    assert not unused, unused


def test_the_layers_below_the_network_know_no_network():
    """placement and the kernels do not import the surrogate package (the network greedy is passed
    to repro.placement.problem.place as a method), and the network's inference not its training."""
    g = import_graph()
    for low in ("repro.placement.problem", "repro.engine.objective", "repro.engine.viewsheds", "repro.maps.environments"):
        assert not any(d.startswith("repro.learned") for d in g[low]), (low, g[low])
    assert not any(d in ("repro.learned.train", "repro.learned.data", "repro.analyses.batches") for d in g["repro.learned.infer"])
    assert "repro.learned.train" not in g["repro.learned.net_greedy"]
    assert "repro.analyses.batches" not in g["repro.learned.data"]
