"""Fixtures of the command-line tests."""

import pytest

#: a minimal scene file: fig. 9's voltage and chamber, everything else the defaults
SCENE = "voltage:\n  phi: 0.12\nair:\n  chamber_volume: 275\n"


@pytest.fixture
def scene(tmp_path, monkeypatch):
    """The minimal scene written as scene.yaml in a fresh working folder."""
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "scene.yaml"
    f.write_text(SCENE)
    return f
