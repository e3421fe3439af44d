"""The built wheel carries its Hydra config (eama/conf) and runs the smoke job outside a checkout."""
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
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(tmp_path / "dist"), str(src)], check=True, capture_output=True)
    wheel = next((tmp_path / "dist").glob("eama-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert {"eama/conf/config.yaml", "eama/conf/profile/authors.yaml", "eama/conf/study/paper.yaml",
            "eama/envs/assets/bug_authors.xml"} <= set(names)
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                   check=True, capture_output=True)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site), "MUJOCO_GL": "egl"}
    where = subprocess.run([sys.executable, "-c", "import eama; print(eama.__file__)"], cwd=work, env=env,
                           check=True, capture_output=True, text=True).stdout.strip()
    assert Path(where).is_relative_to(site), where
    run = work / "run"
    subprocess.run([sys.executable, "-m", "eama.train", "experiment=smoke", f"run_dir={run}", "logger=csv",
                    "eval.video=false"], cwd=work, env=env, check=True, capture_output=True, text=True)
    summary = json.loads((run / "summary.json").read_text())
    assert [p["name"] for p in summary["phases"]] == ["stage1", "stage2"] and (run / "checkpoints" / "last.pt").is_file()
