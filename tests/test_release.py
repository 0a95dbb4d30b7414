"""A release a user can pin (CHANGELOG.md): one version, written once and in the changelog;
a wheel that builds from the project's own files and runs from where it is installed, with
the specs, configs and shipped agents it needs."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import rfdan

ROOT = Path(__file__).resolve().parents[1]


def test_the_version_is_written_once_and_is_the_changelogs_latest():
    assert re.fullmatch(r"\d+\.\d+\.\d+", rfdan.__version__)
    assert "version = attr: rfdan.__version__" in (ROOT / "setup.cfg").read_text()
    releases = re.findall(r"^## (\d+\.\d+\.\d+) — \d{4}-\d\d-\d\d$",
                          (ROOT / "CHANGELOG.md").read_text(), flags=re.M)
    assert releases and releases[0] == rfdan.__version__


def test_the_wheel_builds_installs_and_runs_from_where_it_is_installed(tmp_path):
    source = tmp_path / "source"  # the project's files, none of this checkout's build output
    source.mkdir()
    for name in ("setup.cfg", "pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, source / name)
    shutil.copytree(ROOT / "rfdan", source / "rfdan",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc"))
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-cache-dir"]
    built = subprocess.run([*pip, "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                            "-w", str(tmp_path / "dist"), str(source)],
                           capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stderr[-2000:]
    wheel, = (tmp_path / "dist").glob("rfdan-*.whl")
    assert wheel.name.startswith(f"rfdan-{rfdan.__version__}-")
    names = zipfile.ZipFile(wheel).namelist()
    assert "rfdan/specs/A.yaml" in names and "rfdan/configs/convlstm.yaml" in names
    assert "rfdan/py.typed" in names and any(n.startswith("rfdan/zoo/") and n.endswith(".pt")
                                             for n in names)
    assert not any(n.startswith("tests/") for n in names)
    site = tmp_path / "site"
    installed = subprocess.run([*pip, "install", "--quiet", "--no-deps", "--no-index",
                                "--target", str(site), str(wheel)],
                               capture_output=True, text=True, timeout=300)
    assert installed.returncode == 0, installed.stderr[-2000:]
    # Run from elsewhere, the installed copy first on the path (before this checkout's).
    env = {**os.environ, "PYTHONPATH": str(site)}
    where = subprocess.run([sys.executable, "-c", "import rfdan; print(rfdan.__file__)"],
                           cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert Path(where.stdout.strip()).is_relative_to(site), where.stderr[-2000:]
    version = subprocess.run([sys.executable, "-m", "rfdan", "--version"], cwd=tmp_path,
                             env=env, capture_output=True, text=True, timeout=120)
    assert version.returncode == 0 and rfdan.__version__ in version.stdout, version.stderr
    scored = subprocess.run([sys.executable, "-m", "rfdan", "eval", "--controller",
                             "zoo:A-convlstm", "--spec", "A", "--episodes", "2"], cwd=tmp_path,
                            env=env, capture_output=True, text=True, timeout=300)
    assert scored.returncode == 0, scored.stderr[-2000:]
    assert "cumulative IoU" in scored.stdout
