"""The import graph of the package, read from the sources with ``ast`` (nothing is imported): no module
imports itself through others (no cycles), and the engine (``buffers``, ``crash``, ``consists``) imports
nothing from ``logs`` or ``service`` (docs/architecture.md: floors, each importing only below it).

Every import counts, also one inside a function: a deferred import hides a cycle from Python, not from
the design."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SUBPACKAGES = ("buffers", "crash", "consists", "logs", "service")
ENGINE = ("buffers", "crash", "consists")


def _modules() -> dict[str, Path]:
    """``drawbar.<...>`` module name -> source file, for the package and its subpackages."""
    out = {"drawbar": ROOT / "drawbar" / "__init__.py"}
    for f in (ROOT / "drawbar").glob("*.py"):
        if f.name != "__init__.py":
            out[f"drawbar.{f.stem}"] = f
    for sub in SUBPACKAGES:
        for f in (ROOT / sub).rglob("*.py"):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(["drawbar", *parts])] = f
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules ``name`` imports (``from a import b``: module ``a.b`` when that is a module)."""
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[: len(base) - (node.level - 1)]
                mod = ".".join(anchor + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # ``from pkg import sub`` imports the module ``pkg.sub``; ``from mod import name``, ``mod``
            subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in known]
            targets = subs + ([mod] if len(subs) < len(node.names) else [])
        else:
            continue
        for t in targets:
            # the longest known module the target names (``drawbar.buffers.base.NEVER`` -> ``drawbar.buffers.base``)
            parts = t.split(".")
            for k in range(len(parts), 0, -1):
                cand = ".".join(parts[:k])
                if cand in known:
                    if cand != name:
                        found.add(cand)
                    break
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {name: _imports(name, path, known) for name, path in mods.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                elif nxt in on:
                    low[v] = min(low[v], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def test_the_graph_sees_the_package():
    g = _graph()
    assert len(g) > 50
    # a known edge of each kind: absolute, relative, relative from a package __init__
    assert "drawbar.buffers.base" in g["drawbar.consists.scenario"]
    assert "drawbar.buffers.base" in g["drawbar.buffers.spring"]
    assert "drawbar.consists.scenario" in g["drawbar.consists.builder"]


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles_in_the_engine():
    engine = [c for c in _cycles(_graph()) if any(m.split(".")[1:2] and m.split(".")[1] in ENGINE for m in c)]
    assert engine == []


def test_no_import_cycles_anywhere():
    assert _cycles(_graph()) == []


def test_engine_imports_no_outputs_or_service():
    bad = []
    for name, deps in _graph().items():
        if name.split(".")[1:2] and name.split(".")[1] in ENGINE:
            bad += [(name, d) for d in sorted(deps) if d.split(".")[1:2] and d.split(".")[1] in ("logs", "service")]
    assert bad == []
