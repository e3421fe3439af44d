"""One command-line convention for every command: key=value options, `--help` listing each with its
default, and one-line errors for anything else (eama.utils.cli)."""
import importlib

import pytest

from eama.utils.cli import STRINGS, parse_overrides, usage

# Every `python -m eama.<command>` but train (Hydra itself: its --help is Hydra's), called in-process.
COMMANDS = ["evaluate", "attribute", "render", "crossplay", "report", "status", "results", "describe"]
BENCHES = ["env", "train", "attribution"]


def _main(name):
    return importlib.import_module(f"eama.{name}").main


def _help(capsys, call) -> str:
    with pytest.raises(SystemExit) as stop:
        call()
    assert stop.value.code == 0
    return capsys.readouterr().out


def _options(text: str) -> set[str]:
    lines = text.split("options (key=default):\n", 1)[1].splitlines()
    return {ln.split()[0].split("=")[0] for ln in lines if ln.startswith("  ")}


@pytest.mark.parametrize("name", COMMANDS)
def test_every_command_lists_its_options_and_refuses_other_keys(name, capsys):
    text = _help(capsys, lambda: _main(name)(["--help"]))
    assert text.startswith(f"usage: python -m eama.{name} [key=value ...]")
    listed = _options(text) - {"<section>.<field>"}
    assert listed
    # an unknown key names exactly the keys --help listed
    with pytest.raises(SystemExit) as bad:
        _main(name)(["no_such_option=1"])
    message = str(bad.value.code)
    assert message.startswith(f"eama.{name}: unknown key 'no_such_option'; expected one of ") and "\n" not in message
    assert set(message.split("expected one of ", 1)[1].split(", ")) == listed
    with pytest.raises(SystemExit, match=rf"^eama.{name}: argument 'positional' is not key=value"):
        _main(name)(["positional"])


@pytest.mark.parametrize("name", COMMANDS)
def test_every_commands_help_says_what_each_option_does(name, capsys):
    lines = _help(capsys, lambda: _main(name)(["--help"])).split("options (key=default):\n", 1)[1].splitlines()
    bare = [ln.split()[0] for ln in lines if ln.startswith("  ") and len(ln.split(None, 1)) < 2]
    assert bare == [], f"eama.{name} --help: options without a description: {bare}"


@pytest.mark.parametrize("name,argv", [("attribute", ["mode=agg"]), ("render", ["policy=nobody"])])
def test_a_bad_option_value_is_named_with_the_commands_prefix(name, argv):
    with pytest.raises(SystemExit) as bad:
        _main(name)(argv)
    assert str(bad.value.code).startswith(f"eama.{name}: ") and "\n" not in str(bad.value.code)


@pytest.mark.parametrize("bench", BENCHES)
def test_every_benchmark_lists_its_options(bench, capsys):
    from eama.bench.__main__ import main

    text = _help(capsys, lambda: main([bench, "--help"]))
    assert text.startswith(f"usage: python -m eama.bench {bench} [key=value ...]") and _options(text)
    assert set(BENCHES) <= set(_help(capsys, lambda: main(["--help"])).split("benchmarks: ")[1].strip().split(", "))


def test_parse_overrides_by_hand(capsys):
    defaults = {"paths": [], "seeds": [], "episodes": 32, "fast": False, "out": "x"}
    got = parse_overrides(["paths=[a/b,c]", "seeds=0,2", "episodes=4", "fast=true"], defaults, {"paths": STRINGS})
    assert got == {"paths": ["a/b", "c"], "seeds": [0, 2], "episodes": 4, "fast": True, "out": "x"}
    assert parse_overrides(["paths=a"], defaults, {"paths": STRINGS})["paths"] == ["a"]
    with pytest.raises(SystemExit, match=r"^p: seeds='1,x' is not a valid list of integers$"):
        parse_overrides(["seeds=1,x"], defaults, prog="p")
    with pytest.raises(SystemExit, match=r"^p: fast='maybe' is not a valid bool$"):
        parse_overrides(["fast=maybe"], defaults, prog="p")
    text = usage("eama.x", {"episodes": 32, "fast": False, "seeds": [0, 1]}, {"episodes": "per pairing"}, "Does x.")
    assert text.splitlines() == ["usage: python -m eama.x [key=value ...]", "", "Does x.", "", "options (key=default):",
                                 "  episodes=32  per pairing", "  fast=false", "  seeds=0,1"]


def test_a_commands_defaults_are_its_library_functions():
    """signature_defaults reads keyword defaults (renamed, skipped, None as empty), so a command's
    defaults and the library's cannot drift apart: the crossplay command's are the function's."""
    from eama.utils.cli import signature_defaults

    def toy(paths, out="x", n_boot=200, scenario=None, log=None):
        return paths

    assert signature_defaults(toy, {"n_boot": "bootstrap"}, skip=("log",)) == {"out": "x", "bootstrap": 200, "scenario": ""}
    import eama.analysis.crossplay as lib
    import eama.crossplay as cmd

    assert cmd.DEFAULTS["episodes"] == 32 == __import__("inspect").signature(lib.crossplay).parameters["episodes"].default


@pytest.mark.parametrize("name", ["evaluate", "attribute", "crossplay", "report"])
def test_commands_that_read_runs_take_plugins(name, capsys):
    assert "plugins" in _options(_help(capsys, lambda: _main(name)(["--help"])))


def test_plugins_option_imports_before_anything_is_read(tmp_path, monkeypatch):
    """plugins=[...] on a command that reads checkpoints or run configs imports the modules before
    anything is read (a stored file only names them), and a bad one is a one-line error."""
    import sys

    (tmp_path / "toy_cli_marker_mod.py").write_text("LOADED = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "toy_cli_marker_mod", raising=False)
    args = parse_overrides(["episodes=3", "plugins=[toy_cli_marker_mod]"], {"episodes": 1}, prog="eama.x", plugins=True)
    assert args == {"episodes": 3} and sys.modules["toy_cli_marker_mod"].LOADED
    with pytest.raises(SystemExit, match=r"^eama\.x: plugins=\['no_such_mod_x'\]: cannot import 'no_such_mod_x'") as err:
        parse_overrides(["plugins=no_such_mod_x"], {"episodes": 1}, prog="eama.x", plugins=True)
    assert "\n" not in str(err.value)
    with pytest.raises(SystemExit, match=r"^eama\.x: unknown key 'plugins'"):
        parse_overrides(["plugins=[toy_cli_marker_mod]"], {"episodes": 1}, prog="eama.x")  # a command without runs


@pytest.mark.parametrize("args", [["gpu"], ["env", "device=cuda"], ["train", "device=cuda:1"], ["env", "device=tpu"]])
def test_a_benchmark_on_a_device_this_torch_lacks_is_a_one_line_error(args):
    """Before any work: a CPU-only torch (this machine's) gives the line, not torch's assertion traceback."""
    from eama.bench.__main__ import main
    from eama.utils.cli import device_problem

    if device_problem(args[-1].split("=")[1] if "=" in args[-1] else "cuda") is None:
        pytest.skip("this machine has the CUDA device asked for")
    with pytest.raises(SystemExit) as stop:
        main(args)
    msg = str(stop.value.code)
    assert msg.startswith(f"eama.bench {args[0]}: device=") and "\n" not in msg
    assert ("unknown; expected cpu, cuda or cuda:N" if args[-1] == "device=tpu" else "CUDA device(s); use device=cpu") in msg
