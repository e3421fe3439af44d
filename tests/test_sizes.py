"""Pieces small enough to read (issue 23): no module of eama/ over 400 lines, no function over 60.

A module's size is its line count; a function's is its `def` line to its last line
(end_lineno - lineno + 1, decorators not counted), a nested function measured on its own as well
as inside the one that holds it. Names are `path` for a module and `path::Class.function` for a
function."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60

# Offenders let through for a while, each with its reason (`path::Qualified.name` or a module path);
# empty since 2026-12-24. An entry that no longer offends fails test_every_allowed_entry_still_offends,
# so the set cannot outlive its reason.
ALLOWED: set[str] = set()


def sizes(text: str, name: str) -> dict[str, int]:
    """{name: lines} of the module and of every function in it (`name::Qualified.name`)."""
    out = {name: len(text.splitlines())}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                key = f"{name}::{prefix}{child.name}"
                out[key] = max(out.get(key, 0), child.end_lineno - child.lineno + 1)  # same name twice: the longer
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(text), "")
    return out


def offenders(measured: dict[str, int], max_module: int = MAX_MODULE_LINES,
              max_function: int = MAX_FUNCTION_LINES) -> dict[str, int]:
    return {k: n for k, n in measured.items() if n > (max_function if "::" in k else max_module)}


def _package_sizes() -> dict[str, int]:
    measured = {}
    for path in sorted((ROOT / "eama").rglob("*.py")):
        measured.update(sizes(path.read_text(), path.relative_to(ROOT).as_posix()))
    return measured


def test_no_module_or_function_passes_its_limit():
    found = {k: n for k, n in offenders(_package_sizes()).items() if k not in ALLOWED}
    assert not found, (f"split these (modules <= {MAX_MODULE_LINES} lines, functions <= {MAX_FUNCTION_LINES}): "
                       + ", ".join(f"{k} ({n} lines)" for k, n in sorted(found.items())))


def test_every_allowed_entry_still_offends():
    stale = sorted(ALLOWED - set(offenders(_package_sizes())))
    assert not stale, f"no longer over the limit (or gone): drop them from tests/test_sizes.py ALLOWED: {stale}"


def test_the_measure_on_a_hand_written_module():
    """Sizes counted by hand: a 60-line function passes, a 61-line method does not, a nested function
    is measured on its own, and the module limit applies to the line count."""
    text = ("def short():\n" + "    x = 1\n" * 59  # lines 1-60
            + "\n\nclass C:\n"  # lines 61-63
            + "    def long(self):\n" + "        y = 2\n" * 60  # lines 64-124
            + "\n    @property\n    def outer(self):\n        def inner():\n            return 1\n"
            + "        return inner\n")  # 125-130: blank, decorator, outer 127-130
    measured = sizes(text, "m.py")
    assert measured == {"m.py": 130, "m.py::short": 60, "m.py::C.long": 61, "m.py::C.outer": 4,
                        "m.py::C.outer.inner": 2}
    assert offenders(measured) == {"m.py::C.long": 61}
    assert offenders(measured, max_module=129) == {"m.py": 130, "m.py::C.long": 61}
    assert offenders(measured, max_function=3) == {"m.py::short": 60, "m.py::C.long": 61, "m.py::C.outer": 4}
