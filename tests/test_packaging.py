"""The wheel ships every package and data folder: pyproject lists packages by hand
(the data folders are mapped from the top level), so a new subpackage must be listed."""

from __future__ import annotations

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
