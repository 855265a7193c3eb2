"""Helpers for the tests: the repository's paths and scenes built through the user's path (a config mapping,
validated, with every default from the config schema)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
SRC = ROOT / "src"
TESTS = ROOT / "tests"


def config_path(name: str) -> str:
    """A shipped scene or study file by its stem."""
    return str(CONFIGS / f"{name}.yaml")


def paper_material(k: float = 0.5, jlim: float = 270.0):
    from dedae.model.material import Material

    return Material.paper(k, jlim)


def scene(config: dict | None = None, overrides=(), **replace):
    """The Scene of a config mapping (defaults from the schema); ``replace`` sets Scene fields afterwards
    (e.g. a grid or outputs the config cannot express)."""
    import dataclasses

    from dedae.analyses.scene import scene_from
    from dedae.io.config import load_config

    sc = scene_from(load_config(config or {}, overrides))
    return dataclasses.replace(sc, **replace) if replace else sc
