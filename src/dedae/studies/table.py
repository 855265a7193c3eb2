"""A finished study read back from Python: its table of cases, as rows, a pandas table, or an xarray Dataset over
the varied keys (pandas and xarray come with the optional ``xarray`` extra)."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

from dedae.io.archive import ArchiveError
from dedae.studies.sweep import COLUMNS, read_table

__all__ = ["StudyTable", "load_study_table"]


@dataclass(frozen=True)
class StudyTable:
    """The table ``dedae sweep`` writes (``study.h5``): one row per case, the varied keys as columns.

    ``rows``: one dict per case (runs first, then the quasi-static limit cases); ``varied``: the varied config
    keys, in the study's order; ``descriptions``: what each column means; ``folder``: the study folder (a case's
    archive is ``cases/<case>.h5`` there)."""

    name: str
    folder: str
    varied: tuple
    columns: tuple
    rows: tuple
    descriptions: dict

    def __repr__(self) -> str:
        runs = sum(1 for r in self.rows if r.get("role") == "run")
        return (f"StudyTable({self.name!r}, {len(self.rows)} cases ({runs} runs), varied: "
                f"{', '.join(self.varied) or 'nothing'})")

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
            name = f.attrs.get("name", os.path.basename(os.path.dirname(os.path.abspath(h5))))
            name = name.decode() if isinstance(name, bytes) else str(name)
    except (OSError, KeyError, ValueError) as e:
        raise ArchiveError(f"{h5}: damaged or not a dedae study table ({e})") from None
    varied = tuple(cols[1:cols.index("role")]) if "role" in cols else ()
    desc = {n: d for n, _, d in COLUMNS}
    desc.update({k: f"varied config key {k}" for k in varied})
    return StudyTable(name=name, folder=os.path.dirname(os.path.abspath(h5)), varied=varied, columns=tuple(cols),
                      rows=tuple(rows), descriptions=desc)
