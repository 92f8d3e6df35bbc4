"""The package's import graph has no cycle, and its edges go one way between the wings
(docs/layout.md): every import of every module counts, at the top, inside functions and under
``if TYPE_CHECKING:`` (annotations), read from the source with ast.

An edge goes from a module to the module it names (``from overlap_jax.core.rules import registry``:
to ``overlap_jax.core.rules.registry``; ``from overlap_jax.run.config import Config``: to
``overlap_jax.run.config``). The parent package a submodule import runs first is no edge of its own:
a package's ``__init__`` importing its submodules is how it collects them, and a cycle through
it shows as an edge from a submodule to the package's ``__init__`` names."""

from __future__ import annotations

import ast
import pathlib

import overlap_jax

ROOT = pathlib.Path(overlap_jax.__file__).parent


def _modules() -> dict[str, pathlib.Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = ("overlap_jax",) + path.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imports(name: str, path: pathlib.Path, modules: dict, source: str | None = None) -> set[str]:
    """The package modules ``name`` imports anywhere in its source (``path``'s, or ``source``)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    text = path.read_text() if source is None else source
    for node in ast.walk(ast.parse(text, str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the package, up level - 1
                up = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.add(sub if sub in modules else base)
    return {m for m in out if m in modules and m != name}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (its modules in order, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return path[path.index(n):] + [n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {m: _imports(m, p, modules) for m, p in modules.items()}


def test_the_import_graph_has_no_cycle():
    graph = _graph()
    assert graph["overlap_jax.core.trainer"] >= {"overlap_jax.core.rules.registry", "overlap_jax.envs"}
    cycle = _cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


# ---- the wings: which sub-package a module is in, and which wings it may import ----------------

WINGS = {  # module prefix -> wing (a module is in the wing whose prefix is it or its package)
    "overlap_jax.core": "core",  # inside the compiled program; core.rules: the update rules
    "overlap_jax.envs": "envs",  # the env sources
    "overlap_jax.run": "run",  # host-side running
    "overlap_jax.tools": "tools",  # report, paper, bench, parity, evaluate
}
# The entry wing: the package itself and the thin command modules (``python -m overlap_jax.X``),
# which may import anything.
ENTRY = {"overlap_jax", "overlap_jax.train", "overlap_jax.install", "overlap_jax.paper",
         "overlap_jax.evaluate", "overlap_jax.parity", "overlap_jax.bench", "overlap_jax.report"}
ALLOWED = {  # wing -> the wings its modules may import (its own included)
    "entry": {"entry", "tools", "run", "core", "envs"},
    "tools": {"tools", "run", "core", "envs"},
    "run": {"run", "core", "envs"},
    "core": {"core", "envs"},
    "envs": {"envs"},
}
# ``overlap_jax`` itself (its __init__: the XLA:CPU flag and __version__, imported by checkpoint)
# may be imported from any wing: importing any module of the package runs it first anyway. The
# command modules may not: nothing but the command line imports them.
ROOT_PACKAGE = "overlap_jax"


def _wings_of(module: str) -> list[str]:
    """Every wing ``module`` belongs to (exactly one, for a well-placed module)."""
    out = ["entry"] if module in ENTRY else []
    return out + [w for p, w in WINGS.items() if module == p or module.startswith(p + ".")]


def _wrong_edges(graph: dict[str, set[str]]) -> list[str]:
    """The edges that go against ALLOWED, as ``a (wing) -> b (wing)``."""
    out = []
    for m in sorted(graph):
        (wing,) = _wings_of(m)
        for n in sorted(graph[m]):
            if n == ROOT_PACKAGE:
                continue
            (to,) = _wings_of(n)
            if to not in ALLOWED[wing]:
                out.append(f"{m} ({wing}) -> {n} ({to})")
    return out


def test_every_module_is_in_exactly_one_wing():
    bad = {m: w for m in _modules() if len(w := _wings_of(m)) != 1}
    assert not bad, "modules in no wing or in several (declare them in WINGS / ENTRY): " + ", ".join(
        f"{m}: {w or 'none'}" for m, w in sorted(bad.items()))


def test_imports_go_only_along_the_allowed_arrows():
    wrong = _wrong_edges(_graph())
    assert not wrong, "imports against the wings' arrows (tools -> run -> core -> envs):\n" + \
        "\n".join(wrong)


def test_a_command_module_only_hands_over_to_its_wing():
    """``overlap_jax/X.py`` (a command) imports one package module, ``overlap_jax.<wing>.X``."""
    graph = _graph()
    for m in sorted(ENTRY - {ROOT_PACKAGE}):
        short = m.rpartition(".")[2]
        assert len(graph[m]) == 1 and next(iter(graph[m])).endswith("." + short), (m, graph[m])


# run/'s configuration modules (docs/layout.md), in an order where each imports only those before it:
# schema (the Config type, the option tables) imports none of them, config (load) may read all
CONFIGURATION = ("schema", "checks", "overrides", "grid", "compose", "config")


def test_the_configuration_modules_import_one_way():
    graph = _graph()
    names = [f"overlap_jax.run.{m}" for m in CONFIGURATION]
    for i, m in enumerate(names):
        assert not graph[m] & set(names[i:]), (m, sorted(graph[m] & set(names[i:])))


def test_a_wrong_way_import_is_caught():
    """An upward import added to the core (or envs, or run) fails the arrows' test, named."""
    modules = _modules()
    graph = _graph()
    for name, source, to in [
            ("overlap_jax.core.trainer", "from overlap_jax.run import config", "overlap_jax.run.config"),
            ("overlap_jax.core.options", "def f():\n    from overlap_jax.tools.report import main\n",
             "overlap_jax.tools.report"),
            ("overlap_jax.envs.host", "from overlap_jax.core import networks", "overlap_jax.core.networks"),
            ("overlap_jax.run.rows", "import overlap_jax.tools.bench", "overlap_jax.tools.bench"),
            ("overlap_jax.run.config", "from overlap_jax import train", "overlap_jax.train")]:
        edges = _imports(name, modules[name], modules, source)
        assert edges == {to}, (source, edges)
        wrong = _wrong_edges({**graph, name: graph[name] | edges})
        assert any(w.startswith(name + " (") and w.split(" -> ")[1].startswith(to + " (") for w in wrong), \
            (source, wrong)


def test_the_cycle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
