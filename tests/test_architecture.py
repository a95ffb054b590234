"""The package's structure (docs/architecture.md): the layering rule, no import cycles,
no module over 500 lines.

Every module of wingflap/ is parsed with ``ast``; every import counts, at the top of
a module or inside a function (a function-level import is still a dependency: it runs
whenever the function does, and a cycle through it is still a cycle a reader has to
untangle). The checker is unit-tested on a synthetic package below, so that a broken
checker cannot pass silently.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "wingflap"
MAX_LINES = 500

# Layer of each top-level part of wingflap (docs/architecture.md). A module may import
# its own subpackage and anything of a LOWER layer; never a higher one, nor a peer
# subpackage of the same layer.
LAYERS = {
    "wingflap": 0,
    "paths": 0,
    "units": 0,
    "declarations": 0,
    "extras": 0,
    "results": 1,
    "physics": 2,
    "fmi": 3,
    "fmus": 4,
    "cosim": 5,
    "ssp": 6,
    "check": 6,
    "report": 6,
    "cli": 7,
    "__main__": 8,  # python -m entry points (wingflap/__main__.py, report/__main__.py): they run a cli
}
BASE = {name for name, layer in LAYERS.items() if layer == 0}


@dataclass(frozen=True)
class Import:
    module: str  # the importing module (dotted)
    target: str  # the imported module (dotted; a package means its __init__)
    line: int
    top_level: bool


def modules(root: Path) -> dict[str, Path]:
    """{dotted name: file} of every module under the package folder ``root``."""
    out = {}
    for f in sorted(root.rglob("*.py")):
        parts = list(f.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def imports(root: Path) -> list[Import]:
    """Every import of a module of ``root`` by another, resolved to the module it names.

    ``from pkg import name`` is an import of ``pkg.name`` when that is a module, else of
    ``pkg``; an import of ``pkg.sub`` is not counted as one of ``pkg`` (the package's
    __init__ runs too, but the dependency a reader follows is the one named)."""
    mods = modules(root)
    top = root.name
    out = []
    for mod, f in mods.items():
        tree = ast.parse(f.read_text(encoding="utf-8"), filename=str(f))
        package = mod if f.name == "__init__.py" else mod.rpartition(".")[0]
        top_nodes = {id(n) for n in tree.body}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package
                    for _ in range(node.level - 1):
                        base = base.rpartition(".")[0]
                    origin = f"{base}.{node.module}" if node.module else base
                else:
                    origin = node.module or ""
                names = [f"{origin}.{a.name}" if f"{origin}.{a.name}" in mods else origin for a in node.names]
            else:
                continue
            for name in dict.fromkeys(names):
                if name.split(".")[0] != top:
                    continue
                while name not in mods and "." in name:  # wingflap.x.attr -> wingflap.x
                    name = name.rpartition(".")[0]
                if name != mod:
                    out.append(Import(mod, name, node.lineno, id(node) in top_nodes))
    return out


def part(name: str) -> str:
    """The layer key of a dotted module name: its first part below the package, or
    ``__main__`` for any ``python -m`` entry point (it only hands over to a command line)."""
    parts = name.split(".")
    if parts[-1] == "__main__":
        return "__main__"
    return parts[1] if len(parts) > 1 else parts[0]


def layering_violations(found: list[Import], layers: dict[str, int]) -> list[str]:
    out = []
    for i in found:
        a, b = part(i.module), part(i.target)
        if a == b:
            continue
        if a not in layers or b not in layers:
            unknown = a if a not in layers else b
            out.append(
                f"{i.module} line {i.line}: imports {i.target}; '{unknown}' has no layer "
                "(add it to LAYERS and docs/architecture.md)"
            )
        elif layers[b] > layers[a]:
            out.append(
                f"{i.module} line {i.line}: imports {i.target}: layer {a} ({layers[a]}) may not "
                f"import the higher layer {b} ({layers[b]})"
            )
        elif layers[b] == layers[a] and layers[a] != 0:
            out.append(
                f"{i.module} line {i.line}: imports {i.target}: {a} and {b} are peers "
                f"(layer {layers[a]}) and may not import each other"
            )
    return out


def cycles(found: list[Import]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), sorted."""
    graph: dict[str, set[str]] = {}
    for i in found:
        graph.setdefault(i.module, set()).add(i.target)
        graph.setdefault(i.target, set())
    index, low, stack, on, comps = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(comps)


def describe_cycle(comp: list[str], found: list[Import]) -> str:
    edges = [f"{i.module}:{i.line} -> {i.target}" for i in found if i.module in comp and i.target in comp]
    return "import cycle {" + ", ".join(comp) + "}: " + "; ".join(sorted(set(edges)))


def long_modules(root: Path, limit: int = MAX_LINES) -> list[str]:
    out = []
    for f in modules(root).values():
        n = len(f.read_text(encoding="utf-8").splitlines())
        if n > limit:
            out.append(f"{f.relative_to(root.parent)}: {n} lines (limit {limit})")
    return out


# ------------------------------------------------------------------ the package itself


@pytest.fixture(scope="module")
def found():
    return imports(PACKAGE)


def test_no_import_goes_against_the_layering_rule(found):
    bad = layering_violations(found, LAYERS)
    assert not bad, "imports against the layering rule (docs/architecture.md):\n" + "\n".join(bad)


def test_no_import_cycle(found):
    bad = [describe_cycle(c, found) for c in cycles(found)]
    assert not bad, "\n".join(bad)


def test_no_module_over_500_lines():
    bad = long_modules(PACKAGE)
    assert not bad, "modules over 500 lines (split by job, docs/architecture.md):\n" + "\n".join(bad)


def test_every_subpackage_says_what_it_owns_and_may_import():
    for init in sorted(PACKAGE.glob("*/__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))) or ""
        where = init.relative_to(PACKAGE.parent)
        assert len(doc) > 80 and re.search(r"may\s+import", doc, re.I), (
            f"{where}: no docstring saying what the subpackage owns and may import"
        )


def test_every_part_of_the_package_has_a_layer():
    parts = {
        f.stem if f.is_file() else f.name
        for f in PACKAGE.iterdir()
        if (f.suffix == ".py") or (f / "__init__.py").is_file()
    }
    missing = sorted(parts - set(LAYERS) - {"__init__"})
    assert not missing, f"parts of wingflap/ with no layer in LAYERS: {missing}"


# ------------------------------------------------------------------ the checker can fail


def _write(root: Path, files: dict[str, str]):
    for rel, text in files.items():
        f = root / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text, encoding="utf-8")


def test_the_checker_finds_a_forbidden_import_a_cycle_and_a_long_module(tmp_path):
    pkg = tmp_path / "toy"
    _write(
        pkg,
        {
            "__init__.py": '"""toy"""\n',
            "paths.py": "X = 1\n",
            "low/__init__.py": "",
            "low/a.py": "from toy.paths import X\n\ndef f():\n    from toy.high import b  # upward\n    return b\n",
            "high/__init__.py": "",
            "high/b.py": "from ..low import a\nfrom . import c\n",
            "high/c.py": "import toy.high.b\n" + "x = 1\n" * 600,
            "peer/__init__.py": "",
            "peer/d.py": "from toy.high.b import something\n",
        },
    )
    found = imports(pkg)
    edges = {(i.module, i.target, i.top_level) for i in found}
    assert ("toy.low.a", "toy.paths", True) in edges
    assert ("toy.low.a", "toy.high.b", False) in edges  # function-level counted
    assert ("toy.high.b", "toy.low.a", True) in edges  # relative import resolved
    assert ("toy.high.b", "toy.high.c", True) in edges  # `from . import c` is the module c
    assert ("toy.peer.d", "toy.high.b", True) in edges  # an attribute resolves to its module
    bad = layering_violations(found, {"toy": 0, "paths": 0, "low": 1, "high": 2, "peer": 2})
    assert any(
        b.startswith("toy.low.a line 4: imports toy.high.b: layer low (1) may not import the higher layer high (2)")
        for b in bad
    ), bad
    assert any(b.startswith("toy.peer.d line 1") and "peers" in b for b in bad), bad
    assert len(bad) == 2, bad
    assert cycles(found) == [["toy.high.b", "toy.high.c", "toy.low.a"]]
    assert "toy.low.a:4 -> toy.high.b" in describe_cycle(cycles(found)[0], found)
    long = long_modules(pkg)
    assert len(long) == 1 and long[0].startswith("toy/high/c.py: 601 lines")
    # a part with no layer is named, not ignored
    assert any(
        "'peer' has no layer" in b for b in layering_violations(found, {"toy": 0, "paths": 0, "low": 1, "high": 2})
    )


def test_the_checker_passes_a_clean_package(tmp_path):
    pkg = tmp_path / "toy"
    _write(
        pkg,
        {
            "__init__.py": "",
            "low/__init__.py": "",
            "low/a.py": "import os\n",
            "high/__init__.py": "",
            "high/b.py": "from toy.low import a\n",
        },
    )
    found = imports(pkg)
    assert layering_violations(found, {"toy": 0, "low": 1, "high": 2}) == []
    assert cycles(found) == [] and long_modules(pkg) == []


def test_argparse_lives_in_cli_only(found):
    """Every command line is in wingflap/cli/ (docs/architecture.md): no other module imports argparse."""
    bad = []
    for name, f in modules(PACKAGE).items():
        if part(name) == "cli":
            continue
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Import) and any(a.name == "argparse" for a in node.names)) or (
                isinstance(node, ast.ImportFrom) and node.module == "argparse"
            ):
                bad.append(f"{name} line {node.lineno}: imports argparse (its command line belongs in wingflap/cli/)")
    assert not bad, "\n".join(bad)
