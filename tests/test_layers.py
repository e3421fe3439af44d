"""Imports run one way: command lines on top, libraries below (docs/extending.md, "Layers").

Every `import eama...` in the package, at module level or inside a function, is checked against
the layer of the importing module: a module may import its own layer and the layers below, never
above. Two packages are closed: `eama.envs` imports nothing of eama outside itself (it knows no
policy, evaluation or CLI), and `eama.models` is a leaf (it knows no checkpoint or trainer)."""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "eama"

# (module prefix, layer); the longest matching prefix decides. A new module must be placed here.
LAYERS = [
    ("eama.envs", 0), ("eama.models", 0), ("eama.faults", 0), ("eama.cli", 0), ("eama.atomic", 0), ("eama.study_folders", 0),
    ("eama.config", 1), ("eama.config_compat", 1), ("eama.checkpoint", 1), ("eama.algo", 1), ("eama.probes", 1), ("eama.formation", 1),
    ("eama.ratings", 1), ("eama.provenance", 1), ("eama.claims", 1), ("eama.attribution", 2),
    ("eama.evaluate", 2), ("eama.run_folder", 2), ("eama.metrics_log", 2), ("eama.episode_stats", 2),
    ("eama.curves", 2), ("eama.callbacks", 2), ("eama.collection", 2), ("eama.guards", 2), ("eama.signals", 2), ("eama.experiment", 3),
    ("eama.study", 4), ("eama.report", 4), ("eama.report_data", 4), ("eama.attribution_claims", 4), ("eama.crossplay", 4),
    ("eama.results", 4), ("eama.status", 4),
    ("eama.train", 5), ("eama.attribute", 5), ("eama.bench", 5), ("eama.render", 5),
    ("eama.plugins", 0),
    ("eama", 0),  # the package root (eama/__init__.py) imports nothing of eama
]
CLOSED = {"eama.envs": "the arena knows no policy, evaluation or CLI", "eama.models": "models are a leaf"}
COMMANDS = ("eama.train", "eama.attribute", "eama.bench", "eama.render")  # command lines: nothing below imports them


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
            # `from eama import faults` imports eama.faults; `from eama.x import name` imports eama.x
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
        for pkg, why in CLOSED.items():
            if (me == pkg or me.startswith(pkg + ".")) and not (target == pkg or target.startswith(pkg + ".")):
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
    f.write_text("import os\nfrom eama.config import Config\n\ndef g():\n    from eama.experiment import Experiment\n")
    assert [t for _, t in _eama_imports(f)] == ["eama.config", "eama.experiment"]
    assert _layer("eama.envs.arena") == 0 and _layer("eama.experiment") == 3 and _layer("eama.bench.env") == 5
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
