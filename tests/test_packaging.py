"""The wheel ships every package and data folder: pyproject lists packages by hand
(the data folders are mapped from the top level), so a new subpackage must be listed."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _config():
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]


def test_every_python_package_of_the_source_tree_is_shipped():
    found = {".".join(init.parent.relative_to(ROOT).parts) for init in (ROOT / "pug").rglob("__init__.py")}
    assert found <= set(_config()["packages"]), (
        f"add to pyproject packages: {sorted(found - set(_config()['packages']))}"
    )


def test_every_shipped_data_folder_is_mapped_from_the_top_level_and_holds_its_files():
    config = _config()
    for package, folder in config["package-dir"].items():
        assert package in config["packages"]
        patterns = config["package-data"][package]
        files = [f for pattern in patterns for f in (ROOT / folder).glob(pattern)]
        assert files, f"{folder}/ ships nothing under {patterns}"
    folders = {d.name for d in ROOT.iterdir() if d.is_dir()}
    assert {"grammars", "kb", "scenarios"} <= folders
    assert not list((ROOT / "pug").rglob("*.pug")) and not list((ROOT / "pug").rglob("*.lark"))


def test_bundled_names_resolve_also_inside_a_subfolder(tmp_path, monkeypatch):
    from pug.errors import PugError
    from pug.resources import resolve

    monkeypatch.chdir(tmp_path)
    assert Path(resolve("approach", "scenarios")).is_file()
    assert Path(resolve("families/approach", "scenarios")).is_file()  # pug.gym.ScenarioEnv("families/approach")
    assert resolve("lab/mine", "scenarios") == "lab/mine"  # a path: the loader reports it missing
    with pytest.raises(PugError, match="did you mean 'approach'"):
        resolve("aproach", "scenarios")


def _installed_layout(into: Path) -> Path:
    """The package as a non-editable install lays it out (pyproject's packages, with the
    data folders mapped inside pug/), without building a wheel: a folder for PYTHONPATH."""
    config = _config()
    for package in config["packages"]:
        source = ROOT / config["package-dir"].get(package, package.replace(".", "/"))
        target = into / package.replace(".", "/")
        target.mkdir(parents=True, exist_ok=True)
        patterns = ["*.py", *config["package-data"].get(package, [])]
        for pattern in patterns:
            for f in source.glob(pattern):
                shutil.copy2(f, target / f.name)
    return into


def _pug(site: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run(
        [sys.executable, "-m", "pug.cli", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )


def test_a_learned_file_names_bundled_knowledge_so_it_works_from_another_install(tmp_path):
    """Learned from one install, the file is copied away and used from another install
    once the first is gone: its include of the bundled kb must name no site-packages."""
    first, second = _installed_layout(tmp_path / "venv1"), _installed_layout(tmp_path / "venv2")
    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    work.mkdir()
    elsewhere.mkdir()
    where = _pug(first, work, "--version")  # the layout, not the checkout, is what runs
    assert where.returncode == 0, where.stderr
    learned = _pug(first, work, "learn", "approach", "-o", "learned.pug", "-q")
    assert learned.returncode == 0, learned.stderr
    text = (work / "learned.pug").read_text(encoding="utf-8")
    assert '(include "pug:kb/rover.pug")' in text and "venv1" not in text
    shutil.copy2(work / "learned.pug", elsewhere / "learned.pug")
    shutil.rmtree(first)
    checked = _pug(second, elsewhere, "check", "learned.pug")
    assert checked.returncode == 0, checked.stderr
    rerun = _pug(second, elsewhere, "run", "approach", "--kb", "learned.pug", "--no-learn", "-q")
    assert rerun.returncode == 0, rerun.stderr


def test_the_layout_used_above_is_the_installed_one(tmp_path):
    site = _installed_layout(tmp_path / "site")
    env = {**os.environ, "PYTHONPATH": str(site)}
    code = "import pug, pug.resources as r; print(pug.__file__); print(r.bundled('kb/rover.pug'))"
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert all(line.startswith(str(site)) for line in out.stdout.split()), out.stdout
