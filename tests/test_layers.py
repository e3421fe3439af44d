"""Imports run one way: command lines on top, libraries below (docs/extending.md, "Layers").

Every `import eama...` in the package, at module level or inside a function, is checked against
the layer of the importing module: a module may import its own layer and the layers below, never
above. Three packages are closed: `eama.utils`, the toolbox, imports nothing of eama outside itself;
`eama.envs` imports nothing outside itself and the toolbox (it knows no policy, evaluation or CLI),
and `eama.models` is a leaf the same way (it knows no checkpoint or trainer)."""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "eama"

# (package or module prefix, layer); the longest matching prefix decides. A new subpackage or
# command must be placed here (and in docs/extending.md's table).
LAYERS = [
    ("eama.envs", 0), ("eama.models", 0), ("eama.utils", 0),
    ("eama.algo", 1),
    ("eama.schema", 2),
    ("eama.storage", 3),
    ("eama.evaluation", 4), ("eama.attribution", 4),
    ("eama.training", 5),
    ("eama.studies", 6),
    ("eama.analysis", 7),
    ("eama.train", 8), ("eama.evaluate", 8), ("eama.attribute", 8), ("eama.render", 8), ("eama.bench", 8),
    ("eama.crossplay", 8), ("eama.report", 8), ("eama.status", 8), ("eama.results", 8), ("eama.describe", 8),
    ("eama", 0),  # the package root (eama/__init__.py) imports nothing of eama
]
# closed package -> (why, what outside it it may import)
CLOSED = {"eama.envs": ("the arena knows no policy, evaluation or CLI", ("eama.utils",)),
          "eama.models": ("models are a leaf", ("eama.utils",)),
          "eama.utils": ("the toolbox depends on nothing of eama", ())}
COMMANDS = tuple(m for m, layer in LAYERS if layer == 8)  # command lines: nothing below imports them


def _module(path: Path) -> str:
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _layer(module: str) -> int | None:
    # "eama" is the package root only: a prefix match would give every unplaced module its layer 0
    best = max((p for p, _ in LAYERS if module == p or (p != "eama" and module.startswith(p + "."))), key=len,
               default=None)
    return dict(LAYERS)[best] if best else None


def _eama_imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "eama"]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "eama":
            # `from eama import faults` imports eama.utils.faults; `from eama.x import name` imports eama.x
            subs = [f"{node.module}.{a.name}" for a in node.names]
            out += [(node.lineno, s if (PKG.parent / s.replace(".", "/")).with_suffix(".py").exists()
                     or (PKG.parent / s.replace(".", "/")).is_dir() else node.module) for s in subs]
    return out


MODULES = sorted(PKG.rglob("*.py"))


def test_every_module_has_a_layer():
    missing = [_module(p) for p in MODULES if _layer(_module(p)) is None]
    assert not missing, f"place these modules in tests/test_layers.py LAYERS: {missing}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: _module(p))
def test_imports_run_downward(path):
    me = _module(path)
    mine = _layer(me)
    bad = []
    for line, target in _eama_imports(path):
        if target == me or target.startswith(me + "."):
            continue
        for pkg, (why, allowed) in CLOSED.items():
            if (me == pkg or me.startswith(pkg + ".")) and not any(target == p or target.startswith(p + ".")
                                                                   for p in (pkg, *allowed)):
                bad.append(f"line {line}: {target} ({pkg} is closed: {why})")
        if target != "eama" and any(target == c or target.startswith(c + ".") for c in COMMANDS) \
                and not any(me == c or me.startswith(c + ".") for c in COMMANDS):
            bad.append(f"line {line}: {target} is a command line; libraries never import one")
        theirs = _layer(target)
        if target != "eama" and theirs is not None and mine is not None and theirs > mine:
            bad.append(f"line {line}: {target} (layer {theirs}) is above {me} (layer {mine})")
    assert not bad, f"{me}: " + "; ".join(bad)


def test_the_checker_sees_a_violation(tmp_path):
    """The import walk itself, on a hand-written module: a function-level import is found too."""
    f = tmp_path / "m.py"
    f.write_text("import os\nfrom eama.schema.config import Config\n\ndef g():\n    from eama.training.experiment import Experiment\n")
    assert [t for _, t in _eama_imports(f)] == ["eama.schema.config", "eama.training.experiment"]
    assert _layer("eama.envs.arena") == 0 and _layer("eama.training.experiment") == 5 and _layer("eama.bench.env") == 8
    assert _layer("eama") == 0 and _layer("eama.not_placed_yet") is None  # a new module must be placed


def test_the_layers_table_of_extending_md_is_this_one():
    """docs/extending.md's table places every module where LAYERS does (a new module goes in both)."""
    import re

    doc = (Path(__file__).resolve().parents[1] / "docs" / "extending.md").read_text()
    table = {}
    for layer, modules in re.findall(r"^\| (\d) \| (.+?) \|", doc, re.M):
        for m in re.findall(r"`(eama(?:\.\w+)+)`", modules):
            table[m] = int(layer)
    assert table == {m: n for m, n in LAYERS if m != "eama"}


def _import_graph() -> dict[str, set[str]]:
    """Module -> the eama modules it imports (module level or inside a function), package roots
    resolved to their __init__ module."""
    known = {_module(p) for p in MODULES}
    graph = {}
    for p in MODULES:
        me = _module(p)
        graph[me] = {t for _, t in _eama_imports(p) if t in known and t != me}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    """No two modules import each other, directly or around a loop, function-level imports counted
    (the layer rule alone allows a cycle inside one layer)."""
    assert _cycles(_import_graph()) == []


def test_the_cycle_check_finds_a_loop():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
