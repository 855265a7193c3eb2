"""The shipped scenes: the paper's configs (and studies) installed with the package, found by name.

They live in the package folder ``dedae/scenes/`` (the repository's ``configs/`` is the same folder), so a built
wheel carries them and ``dedae run fig09_constant_phi012_vc275`` works from any folder. A name is a file stem
there (``.yaml`` may be added); a path that exists always wins over a shipped scene of the same name.

>>> scene_path("fig09_constant_phi012_vc275").name
'fig09_constant_phi012_vc275.yaml'
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

__all__ = ["Scene", "SCENES_DIR", "shipped_scenes", "scene_path", "resolve_file"]

#: The installed folder of shipped scene and study files.
SCENES_DIR = Path(str(resources.files("dedae").joinpath("scenes")))
_SUFFIXES = (".yaml", ".yml")


@dataclass(frozen=True)
class Scene:
    """One shipped file: ``name`` (its stem, what ``dedae run`` accepts), ``kind`` ("scene" for a run's config,
    "study" for a ``dedae sweep`` study), ``description`` (the first sentence of its leading comment) and ``path``."""

    name: str
    kind: str
    description: str
    path: Path


#: abbreviations whose full stop does not end a sentence ("figs. 9-11")
_ABBREVIATIONS = ("fig", "figs", "eq", "eqs", "e.g", "i.e", "cf", "sec")
_LONGEST = 110  # characters: one terminal line beside the name


def _description(path: Path) -> str:
    """The file's leading ``#`` comment block as one line: its first clause (up to a '; ' or a sentence end
    outside brackets), cut at a comma (else a space) before 110 characters if still longer."""
    lines = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    text = " ".join(x for x in lines if x)
    cut = _first_break(text, ("; ", ". "))
    if cut is not None:
        text = text[:cut]
    if len(text) > _LONGEST:
        comma = _first_break(text[:_LONGEST][::-1], (" ,",), reverse=True)
        head = text[:_LONGEST - comma - 1] if comma is not None else text[:_LONGEST].rsplit(" ", 1)[0]
        return head.rstrip(" .;,") + " ..."
    return text.rstrip(" .;,")


def _first_break(text: str, seps: tuple, reverse: bool = False) -> int | None:
    """Index of the first separator at bracket depth 0 that ends a clause (not an abbreviation's stop).
    ``reverse``: ``text`` is reversed, so the brackets count the other way round."""
    opening, closing = (")]}", "([{") if reverse else ("([{", ")]}")
    depth = 0
    for i, ch in enumerate(text):
        if ch in opening:
            depth += 1
        elif ch in closing:
            depth = max(0, depth - 1)
        elif depth == 0 and any(text.startswith(sep, i) for sep in seps):
            word = text[:i].rsplit(" ", 1)[-1].lower()
            if not reverse and ch == "." and word in _ABBREVIATIONS:
                continue
            return i
    return None


def shipped_scenes() -> tuple[Scene, ...]:
    """Every shipped file, sorted by name: the paper's scenes first-class, studies marked as such."""
    out = []
    for p in sorted(SCENES_DIR.glob("*.yaml")):
        kind = "study" if p.stem.startswith("study_") else "scene"
        out.append(Scene(name=p.stem, kind=kind, description=_description(p), path=p))
    return tuple(out)


def scene_path(name) -> Path | None:
    """The shipped file called ``name`` (stem, or stem + .yaml/.yml), or None. A name with a folder part is
    never a shipped scene."""
    text = os.fspath(name)
    if not text or os.sep in text or (os.altsep and os.altsep in text) or "/" in text:
        return None
    stem = text
    for suffix in _SUFFIXES:
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
    p = SCENES_DIR / f"{stem}.yaml"
    return p if stem and p.is_file() else None


def resolve_file(path_or_name) -> Path:
    """The file to read for ``path_or_name``: the path itself if it exists (or names a folder or has a folder
    part), else the shipped scene of that name, else the path unchanged (its reader then says "no such file")."""
    p = Path(path_or_name)
    if p.exists():
        return p
    shipped = scene_path(path_or_name)
    return shipped if shipped is not None else p
