"""A finished study from Python (dedae.load_study): rows, a pandas table and an xarray Dataset over the varied
keys, from the study.h5 that dedae sweep writes."""

from __future__ import annotations

import math

import pytest

import dedae
from dedae.io.archive import ArchiveError
from dedae.studies import sweep

pytest.importorskip("xarray")

BASE = {"voltage": {"program": "ramp", "rate": 1.0, "phi_end": 0.2}, "numerics": {"cells": 10}}


def _written(tmp_path):
    study = sweep.load_study({"name": "t", "base": BASE, "folder": str(tmp_path / "t"), "limits": True,
                              "vary": {"voltage.rate": [0.5, 1.0, 2.0], "air.chamber_volume": [275, 525]}})
    # what a finished case's archive would say: phi_c rising with the rate, falling with the chamber
    rows = {}
    for c in study.cases:
        rate = c.params.get("voltage.rate", math.nan)
        vc = c.params["air.chamber_volume"]
        phi_c = 0.1 + 0.01 * rate - 0.0001 * vc if c.role == "run" else (0.18 if c.role == "short_limit" else 0.1)
        rows[c.key] = {"status": "complete", "critical_kind": "snap_through", "critical_phi": phi_c}
    sweep.write_table(study, sweep.table(study, rows), {"cases": len(study.cases)})
    return study


def test_a_study_as_rows_pandas_and_xarray(tmp_path):
    study = _written(tmp_path)
    st = dedae.load_study(study.folder)
    assert st.varied == ("voltage.rate", "air.chamber_volume")
    assert len(st.rows) == len(study.cases) == 6 + 4  # 6 runs, short and long limits of both chambers
    assert "6 runs" in repr(st)
    df = st.to_pandas(role="run")
    assert len(df) == 6 and set(df["role"]) == {"run"}
    ds = st.to_xarray()
    assert ds["critical_phi"].dims == ("voltage.rate", "air.chamber_volume")
    assert ds["critical_phi"].shape == (3, 2)
    assert float(ds["critical_phi"].sel({"voltage.rate": 2.0, "air.chamber_volume": 525})) == pytest.approx(
        0.1 + 0.02 - 0.0525)
    assert float(ds["short_limit_phi"].sel({"voltage.rate": 0.5, "air.chamber_volume": 275})) == 0.18
    assert st.archive(st.rows[0]).endswith(f"cases/{st.rows[0]['case']}.h5")
    assert [r["case"] for r in dedae.load_study(f"{study.folder}/study.h5").rows] == [r["case"] for r in st.rows]


def test_no_study_there_is_an_archive_error(tmp_path):
    with pytest.raises(ArchiveError, match="study.h5"):
        dedae.load_study(tmp_path)
