"""Shipped scenes (dedae.io.scenes, `dedae scenes`): installed with the package, one copy, found by name from any
folder, also as a study's base."""

from __future__ import annotations

import pytest

from dedae import cli
from dedae.io.config import ConfigError, load_config
from dedae.io.scenes import SCENES_DIR, resolve_file, scene_path, shipped_scenes
from dedae.studies import sweep
from support import ROOT


def test_configs_folder_and_package_scenes_cannot_drift():
    """The repository's configs/ is the package's scenes folder: same names, byte for byte the same files."""
    configs = {p.name: p.read_bytes() for p in (ROOT / "configs").glob("*.yaml")}
    package = {p.name: p.read_bytes() for p in SCENES_DIR.glob("*.yaml")}
    assert configs and configs == package
    assert SCENES_DIR.parent.name == "dedae"  # inside the package, so a wheel carries it


def test_the_wheel_ships_the_scenes():
    text = (ROOT / "pyproject.toml").read_text()
    assert '"scenes/*.yaml"' in text


def test_a_scene_by_name_from_any_folder_is_the_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    by_name = load_config("fig09_constant_phi012_vc275", ["numerics.cells=12"])
    by_file = load_config(SCENES_DIR / "fig09_constant_phi012_vc275.yaml", ["numerics.cells=12"])
    assert by_name.data == by_file.data
    assert by_name.name == "fig09_constant_phi012_vc275"
    assert by_name.get("voltage.phi") == 0.12 and by_name.get("air.chamber_volume") == 275
    assert load_config("fig09_constant_phi012_vc275.yaml").data == load_config(by_file.source).data


def test_an_existing_path_wins_over_a_shipped_scene(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "default.yaml").write_text("voltage: {phi: 0.05}\n")
    assert load_config("default.yaml").get("voltage.phi") == 0.05
    assert load_config("default").get("voltage.phi") == 0.12  # no file called 'default': the shipped one


@pytest.mark.parametrize("name", ["nosuch", "sub/fig09_constant_phi012_vc275", ""])
def test_unknown_name_is_one_error_pointing_at_the_list(tmp_path, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    assert scene_path(name) is None
    if name:
        with pytest.raises(ConfigError) as e:
            load_config(name)
        assert "dedae scenes" in str(e.value) and "\n" not in str(e.value)
    assert resolve_file("nosuch").name == "nosuch"


def test_cli_scenes_one_line_each(capsys):
    assert cli.main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    scenes = shipped_scenes()
    assert len(lines) == len(scenes) == len(list(SCENES_DIR.glob("*.yaml")))
    for line, s in zip(lines, scenes):
        name, kind, description = line.split(None, 2)
        assert name == s.name and kind == s.kind == ("study" if name.startswith("study_") else "scene")
        assert 10 < len(description) <= 120
        assert description.count("(") == description.count(")")  # cut outside brackets
    assert any(line.startswith("fig09_constant_phi012_vc275 ") and "phi = 0.12" in line for line in lines)


def test_a_study_base_may_name_a_shipped_scene(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    study = sweep.load_study({"name": "s", "base": "fig09_constant_phi012_vc275", "folder": str(tmp_path / "s"),
                              "vary": {"air.chamber_volume": [275, 525]}})
    assert [c.config["air"]["chamber_volume"] for c in study.cases] == [275, 525]
    assert all(c.config["voltage"]["phi"] == 0.12 for c in study.cases)


def test_a_shipped_study_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    study = sweep.load_study("study_fig12_fig15")
    assert study.name == "study_fig12_fig15" and len(study.cases) >= 4
