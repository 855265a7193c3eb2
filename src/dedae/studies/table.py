"""A finished study read back from Python: its table of cases, as rows, a pandas table, or an xarray Dataset over
the varied keys (pandas and xarray come with the optional ``xarray`` extra)."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

from dedae.io.archive import ArchiveError
from dedae.studies.sweep import COLUMNS, read_table

__all__ = ["StudyTable", "load_study_table", "is_study_table"]


@dataclass(frozen=True)
class StudyTable:
    """The table ``dedae sweep`` writes (``study.h5``): one row per case, the varied keys as columns.

    ``rows``: one dict per case (runs first, then the quasi-static limit cases); ``varied``: the varied config
    keys, in the study's order; ``descriptions``: what each column means; ``folder``: the study folder (a case's
    archive is ``cases/<case>.h5`` there); ``attrs``: the file's attributes (``study_yaml``, ``dedae_version``,
    ``updated``, ``cases``, ``runs``, ``wall_s``)."""

    name: str
    folder: str
    varied: tuple
    columns: tuple
    rows: tuple
    descriptions: dict
    attrs: dict

    def __repr__(self) -> str:
        runs = sum(1 for r in self.rows if r.get("role") == "run")
        return (f"StudyTable({self.name!r}, {len(self.rows)} cases ({runs} runs), varied: "
                f"{', '.join(self.varied) or 'nothing'})")

    def summary(self) -> dict:
        """The JSON object of ``dedae info STUDY/study.h5 --json`` (strict JSON types, NaN as null)."""
        from dedae.io.archive import json_safe

        a = self.attrs
        return json_safe({"kind": "study", "name": self.name, "varied": list(self.varied), "cases": len(self.rows),
                          "status": self.status_counts(), "dedae_version": str(a.get("dedae_version", "")),
                          "updated": str(a.get("updated", "")), "wall_s": a.get("wall_s"),
                          "rows": list(self.rows)})

    def status_counts(self) -> dict:
        """How many cases have each status (``failed: ...`` and ``error: ...`` counted by their word)."""
        out: dict[str, int] = {}
        for r in self.rows:
            word = str(r["status"]).split(":", 1)[0]
            out[word] = out.get(word, 0) + 1
        return out

    def archive(self, row: dict) -> str:
        """The path of a row's case archive (``dedae.load`` reads it)."""
        return os.path.join(self.folder, "cases", f"{row['case']}.h5")

    def to_pandas(self, role: str | None = None):
        """The table as a :class:`pandas.DataFrame` (empty cells NaN); ``role`` ("run", "short_limit",
        "long_limit") keeps those rows only."""
        pd = _require("pandas")
        rows = [r for r in self.rows if role is None or r.get("role") == role]
        return pd.DataFrame([{c: _cell(r.get(c)) for c in self.columns} for r in rows], columns=list(self.columns))

    def to_xarray(self):
        """The run cases as an :class:`xarray.Dataset` with one dimension per varied key (named by the key,
        e.g. ``voltage.rate``): ``ds["critical_phi"].sel({"voltage.rate": 1.0})``. Every other column is a
        variable; the limit cases enter as the runs' ``short_limit_phi`` / ``long_limit_phi``."""
        _require("xarray")
        df = self.to_pandas(role="run")
        if not self.varied:
            return df.to_xarray()
        return df.set_index(list(self.varied)).to_xarray()


def _cell(v):
    """A table cell as pandas wants it: empty strings of numeric columns are NaN."""
    return math.nan if v is None else v


def _require(module: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(f"{module} is needed for this: pip install 'dedae[xarray]'") from None


def is_study_table(path) -> bool:
    """True when ``path`` is a study table that ``dedae sweep`` wrote (an HDF5 file with a ``study_yaml``
    attribute and a ``cases`` group); never raises."""
    try:
        import h5py

        with h5py.File(os.fspath(path), "r") as f:
            return "study_yaml" in f.attrs and "cases" in f and "columns" in f["cases"].attrs
    except Exception:
        return False


def load_study_table(path) -> StudyTable:
    """The study in folder ``path`` (or its ``study.h5``) as a :class:`StudyTable`."""
    import h5py

    path = os.fspath(path)
    h5 = os.path.join(path, "study.h5") if os.path.isdir(path) else path
    if not os.path.isfile(h5):
        raise ArchiveError(f"{h5}: no such study table (dedae sweep writes <folder>/study.h5)")
    try:
        rows = read_table(h5)
        with h5py.File(h5, "r") as f:
            cols = json.loads(f["cases"].attrs["columns"])
            attrs = {k: (v.decode() if isinstance(v, bytes) else v.item() if hasattr(v, "item") else v)
                     for k, v in f.attrs.items()}
    except Exception as e:
        reason = str(e).splitlines()[0][:200] if str(e).strip() else type(e).__name__
        raise ArchiveError(f"{h5}: damaged or not a dedae study table ({reason})") from None
    name = str(attrs.get("name", os.path.basename(os.path.dirname(os.path.abspath(h5)))))
    varied = tuple(cols[1:cols.index("role")]) if "role" in cols else ()
    desc = {n: d for n, _, d in COLUMNS}
    desc.update({k: f"varied config key {k}" for k in varied})
    return StudyTable(name=name, folder=os.path.dirname(os.path.abspath(h5)), varied=varied, columns=tuple(cols),
                      rows=tuple(rows), descriptions=desc, attrs=attrs)
