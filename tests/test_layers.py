"""The package's imports go one way: no import cycle between modules, and no subpackage imports a
subpackage of a higher layer. Every import counts, also those inside functions (a lazy import is still
a dependency; it only hides the cycle from Python)."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

# lowest first; a subpackage may import its own layer's and lower layers' subpackages
LAYERS = (
    ("utils",),
    ("geometry", "render"),
    ("models", "metrics"),
    ("remesh", "codec", "losses"),
    ("data",),
    ("lit", "callbacks", "pretrained", "report", "generation"),
    ("cli",),
)
LAYER_OF = {pkg: i for i, names in enumerate(LAYERS) for pkg in names}


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in (SRC / "topomesh").rglob("*.py")}


def imported(mod: str, path: Path, known: set[str]) -> set[str]:
    """The topomesh modules that ``mod`` imports (``from topomesh.x import y`` names ``topomesh.x.y``
    when that is a module, else ``topomesh.x``)."""
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            targets = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in known else stem for a in node.names]
        else:
            continue
        out.update(t for t in targets if t.split(".")[0] == "topomesh" and t != mod)
    return out


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {m: {t for t in imported(m, p, known) if t in known} for m, p in mods.items()}


def subpackage(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_subpackage_has_a_layer():
    missing = sorted({s for m in modules() if (s := subpackage(m)) and s not in LAYER_OF
                      and not (SRC / "topomesh" / f"{s}.py").exists()})
    assert not missing, f"subpackages without a layer in LAYERS: {missing}"


def test_no_import_from_a_higher_layer():
    bad = []
    for mod, targets in graph().items():
        a = subpackage(mod)
        for t in targets:
            b = subpackage(t)
            if a in LAYER_OF and b in LAYER_OF and LAYER_OF[b] > LAYER_OF[a]:
                bad.append(f"{mod} -> {t}")
    assert not bad, "imports from a higher layer:\n" + "\n".join(sorted(bad))


def find_cycle(g: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``g`` (a list of modules, first == last), or None. A package's
    ``__init__`` importing its own modules is not a cycle by itself, so edges into a package's
    ``__init__`` from inside that package are left out."""
    def inside(m, pkg):
        return m.startswith(pkg + ".")

    edges = {m: {t for t in ts if not inside(m, t)} for m, ts in g.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in sorted(edges.get(m, ())):
            if state.get(t) == 1:
                return [*stack[stack.index(t):], t]
            if t not in state and (c := visit(t)):
                return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(edges):
        if m not in state and (c := visit(m)):
            return c
    return None


def test_no_import_cycle():
    cycle = find_cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    # a package __init__ re-exporting its own module is not a cycle
    assert find_cycle({"p": {"p.m"}, "p.m": {"p"}}) is None
