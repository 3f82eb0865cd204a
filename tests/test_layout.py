"""The package's layout: its import graph has no circle and no private name crosses a module.

Every import counts, those inside functions too: a lazy import hides a circle from
Python, not from a reader. Run as a script to print the graph, each module with the
package modules it imports::

    python tests/test_layout.py
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "pursuit"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports(path: Path, known: dict[str, Path]) -> list[tuple[str, str, int]]:
    """``(module, name, line)`` for each package module or name that ``path`` imports (name
    ``""``: the module itself)."""
    here = module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, "", node.lineno) for a in node.names if a.name.split(".")[0] == "pursuit"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = ".".join(base[:len(base) - node.level + 1] + ([node.module] if node.module else []))
            elif (node.module or "").split(".")[0] == "pursuit":
                base = node.module
            else:
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((sub, "", node.lineno) if sub in known else (base, a.name, node.lineno))
    return out


def graph() -> dict[str, set[str]]:
    """Each module, and the package modules it imports. Importing ``a.b.c`` runs ``a`` and
    ``a.b`` too, but a package's ``__init__`` that only says what its folder holds is not
    a dependency worth a circle: an edge goes to the module named."""
    known = modules()
    return {m: {target for target, _, _ in imports(p, known) if target in known and target != m}
            for m, p in known.items()}


def circles(g: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(g.get(v, ())):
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

    sys.setrecursionlimit(10_000)
    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_the_import_graph_has_no_circle():
    found = circles(graph())
    assert not found, "import circles: " + "; ".join(" <-> ".join(c) for c in found)


def test_config_imports_nothing_of_the_package():
    assert graph()["pursuit.config"] == set()


def test_the_model_imports_only_the_config_and_itself():
    g = graph()
    for m in g:
        if m.startswith("pursuit.model"):
            assert all(t == "pursuit.config" or t.startswith("pursuit.model") for t in g[m]), (m, g[m])


def test_no_private_name_is_imported_across_modules():
    known = modules()
    crossing = [f"{module_name(p)}:{line} imports {target}.{name}"
                for p in known.values() for target, name, line in imports(p, known)
                if name.startswith("_") and not name.startswith("__")]
    assert not crossing, "\n".join(crossing)


if __name__ == "__main__":
    g = graph()
    for m in sorted(g):
        print(m, "->", ", ".join(sorted(t.removeprefix("pursuit.") for t in g[m])) or "-")
    found = circles(g)
    print("circles:", "; ".join(" <-> ".join(c) for c in found) if found else "none")
