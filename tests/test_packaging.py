"""The built wheel carries its Hydra config (conf) and, installed in a fresh venv, runs the smoke job
outside a checkout."""
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_wheel_ships_conf_and_trains_from_an_install(tmp_path):
    # Build the wheel from this tree (no isolation: setuptools is in the environment), install it
    # alone into a folder, and run from elsewhere with that folder first on the path, so the
    # checkout's eama/ (and its conf/) is out of reach.
    # (from a copy of the sources: an in-tree build would leave build/ and *.egg-info in the checkout)
    import shutil

    src = tmp_path / "src"
    shutil.copytree(ROOT / "eama", src / "eama", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "conf", src / "conf", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(tmp_path / "dist"), str(src)], check=True, capture_output=True)
    wheel = next((tmp_path / "dist").glob("eama-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert {"eama/conf/config.yaml", "eama/conf/profile/authors.yaml", "eama/conf/study/paper.yaml",
            "eama/envs/assets/bug_authors.xml"} <= set(names)
    # A fresh venv: the wheel installed into its own site-packages, the dependencies (torch, mujoco, ...)
    # reached through a .pth line to this environment's site-packages (whose .pth files, the
    # checkout's editable install among them, a plain path entry does not run).
    import site as site_mod
    import sysconfig

    fresh = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(fresh)], check=True, capture_output=True)
    py = fresh / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    deps = [p for p in {sysconfig.get_paths()["purelib"], *site_mod.getsitepackages()} if Path(p).is_dir()]
    (site / "_eama_test_deps.pth").write_text("\n".join(sorted(deps)) + "\n")
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                   check=True, capture_output=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")} | {"MUJOCO_GL": "egl"}
    where = subprocess.run([str(py), "-c", "import eama; print(eama.__file__)"], cwd=work, env=env,
                           check=True, capture_output=True, text=True).stdout.strip()
    assert Path(where).is_relative_to(site), where  # the wheel's copy, not the checkout's
    run = work / "run"
    subprocess.run([str(py), "-m", "eama.train", "experiment=smoke", f"run_dir={run}", "logger=csv",
                    "eval.video=false"], cwd=work, env=env, check=True, capture_output=True, text=True)
    summary = json.loads((run / "summary.json").read_text())
    assert [p["name"] for p in summary["phases"]] == ["stage1", "stage2"] and (run / "checkpoints" / "last.pt").is_file()


def test_gpu_extra_is_pinned_and_pulls_no_cuda_libraries():
    """The gpu extra's packages are pinned in constraints.txt, and what they require (installed
    metadata, extras left out, followed down) holds no CUDA library, JAX or torch: a CPU install of
    '.[gpu]' downloads warp-lang's one wheel and never touches the torch pin."""
    import importlib.metadata as md
    import re

    import pytest

    extra = re.findall(r'"([^"]+)"', re.search(r"^gpu = \[(.*)\]", (ROOT / "pyproject.toml").read_text(), re.M).group(1))
    pins = dict(re.findall(r"^([A-Za-z0-9_.-]+)==(\S+)", (ROOT / "constraints.txt").read_text(), re.M))
    norm = lambda n: re.sub(r"[-_.]+", "-", n).lower()  # noqa: E731
    pins = {norm(k): v for k, v in pins.items()}
    assert extra and all(norm(p) in pins for p in extra), (extra, sorted(pins))
    try:
        todo, seen = [norm(p) for p in extra], set()
        while todo:
            name = todo.pop()
            if name in seen:
                continue
            seen.add(name)
            dist = md.distribution(name)
            assert dist.version == pins.get(name, dist.version), (name, dist.version)  # the pinned version installed
            for req in dist.requires or []:
                if "extra ==" not in req:
                    todo.append(norm(re.match(r"[A-Za-z0-9_.-]+", req).group(0)))
    except md.PackageNotFoundError as err:
        pytest.skip(f"the gpu extra is not installed ({err})")
    assert not [n for n in seen if n.startswith(("nvidia", "cuda", "jax", "torch"))], sorted(seen)
    assert {"mujoco-warp", "warp-lang"} <= seen


def test_the_package_list_names_every_package_folder():
    """pyproject.toml lists its packages (find() cannot map the top-level conf/ as eama.conf): every
    folder of eama/ with an __init__.py, plus eama.conf, and nothing else."""
    import re

    listed = re.search(r"^packages = \[(.*?)\]", (ROOT / "pyproject.toml").read_text(), re.M | re.S).group(1)
    listed = set(re.findall(r'"([\w.]+)"', listed))
    folders = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "eama").rglob("__init__.py")}
    assert listed == folders | {"eama.conf"}, (sorted(listed ^ (folders | {"eama.conf"})))
