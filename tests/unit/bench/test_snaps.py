"""The snap-consistency bench (dedae bench --snaps): what it derives from its runs, and one real scene coarse."""

from __future__ import annotations

import math

import pytest

from dedae import cli
from dedae.bench import snaps


def _s(cells, rtol, n, t):
    return snaps.SnapSetting(cells=cells, rtol=rtol, snaps=n, first_snap_t=t, status="complete", wall_s=0.0)


def test_order_and_agreement_from_the_four_runs():
    # fold time error 3 rtol: changes 2.7e-6 and 2.7e-7 per decade -> order 1
    row = snaps.SnapConsistency("x", _s(20, 1e-6, 1, 1.0 + 3e-6), _s(40, 1e-6, 1, 1.0),
                                _s(20, 1e-7, 1, 1.0 + 3e-7), _s(20, 1e-8, 1, 1.0 + 3e-8))
    assert row.counts_agree and row.rtol_order == pytest.approx(1.0, abs=1e-6)
    extra = snaps.SnapConsistency("y", _s(20, 1e-6, 2, 1.0), _s(40, 1e-6, 1, 1.0),
                                  _s(20, 1e-7, 1, 1.0), _s(20, 1e-8, 1, 1.0))
    assert not extra.counts_agree and math.isnan(extra.rtol_order)  # no change: no order to tell
    text = snaps.report([row, extra], 20)
    assert "counts agree on 1 of 2 scenes" in text and "**no**" in text


def test_every_shipped_transient_scene_is_listed():
    names = snaps.transient_scenes()
    assert "fig07_relax_fixed_vc5000" in names and "fig12_ramp_K05_vc525" in names
    assert not any(n.startswith(("fig04_", "study_")) for n in names)


def test_one_scene_coarse_snaps_once_at_every_setting():
    row = snaps.consistency(["fig09_constant_phi012_vc275"], cells=12, rtol=1e-5, log=lambda s: None)[0]
    assert row.counts_agree and row.coarse.snaps == 1
    assert abs(row.coarse.first_snap_t - 0.3118) < 2e-3  # the S1 fold, t = 0.31176 converged


def test_snaps_below_four_cells_is_the_one_line_error(capsys, tmp_path):
    assert cli.main(["bench", "--snaps", "2", "-o", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dedae: error: --snaps")
