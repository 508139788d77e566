"""The package layout's one direction of dependency (docs/architecture.md), read from the source.

Every ``import`` and ``from ... import`` in foamfx/, exporters/ and benchmarks/ --
at module level or inside a function -- is collected with ``ast``. The test
fails on a cycle between modules and on an import against the layer order:
a module may import its own package or a package of a lower layer, never a
sibling of its own layer or one above it.
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: Packages from the bottom up; packages on one line are siblings that must not import each other.
LAYERS = [
    ["foamfx.core"],
    ["foamfx.kernels"],
    ["foamfx.io"],
    ["foamfx.scene"],
    ["foamfx.world"],
    ["foamfx.solver", "foamfx.importer"],
    ["foamfx.render"],
    ["foamfx.foam", "exporters"],
    ["foamfx.inspect"],
    ["foamfx.farm"],
    ["foamfx.pipeline"],
    ["foamfx.experiments"],
    ["foamfx.cli"],
    ["benchmarks"],
]
RANK = {pkg: i for i, line in enumerate(LAYERS) for pkg in line}
TOP = {"foamfx"}  # the package's __init__: the version and the public cache API, importable from anywhere
#: Top-level modules that belong to a layer: the public face of the caches, ``python -m foamfx``.
ALIASES = {"foamfx.cache": "foamfx.io", "foamfx.__main__": "foamfx.cli"}


def modules():
    found = {}
    for folder in ("foamfx", "exporters", "benchmarks"):
        for path in (ROOT / folder).rglob("*.py"):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            found[name.removesuffix(".__init__")] = path
    return found


def imports(path, name, known):
    """The foamfx/exporters/benchmarks modules that ``path`` imports (resolved to modules, not names)."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                out.add(t)
    return out


def graph():
    known = modules()
    return {name: imports(path, name, known) for name, path in known.items()}


def layer_of(module):
    if module in ALIASES:
        return ALIASES[module]
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        key = ".".join(parts[:n])
        if key in RANK:
            return key
    return None


def test_every_module_has_a_layer():
    missing = sorted(m for m in graph() if m not in TOP and layer_of(m) is None)
    assert not missing, f"modules outside every layer of LAYERS: {missing}"


def test_imports_follow_the_layer_order():
    wrong = []
    for src, targets in graph().items():
        if src in TOP:
            continue
        a = layer_of(src)
        for t in targets:
            if t in TOP:
                continue
            b = layer_of(t)
            if b != a and RANK[b] >= RANK[a]:
                wrong.append(f"{src} -> {t}")
    assert not wrong, "imports against the layer order:\n" + "\n".join(sorted(wrong))


#: The water solver is read back by nothing but the layers that run it: the foam pass,
#: exporters, renderer, importer and inspection see water only through its cache files.
SOLVER_RUNNERS = {"foamfx.solver", "foamfx.pipeline", "foamfx.experiments", "foamfx.cli", "benchmarks"}


def test_nothing_imports_the_solver_back():
    wrong = sorted(f"{src} -> {t}" for src, targets in graph().items() for t in targets
                   if layer_of(t) == "foamfx.solver" and layer_of(src) not in SOLVER_RUNNERS)
    assert not wrong, "the solver imported back:\n" + "\n".join(wrong)


def _cycles(g):
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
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

    for v in g:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    g = graph()
    # a package's __init__ importing its own submodules is not a cycle of the design
    g = {m: {t for t in ts if not (m.startswith(t + ".") and t in g)} for m, ts in g.items()}
    cycles = _cycles(g)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_finder_finds_cycles():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_few_loose_modules_at_the_top():
    loose = sorted(p.name for p in (ROOT / "foamfx").glob("*.py"))
    assert len(loose) <= 10, loose
