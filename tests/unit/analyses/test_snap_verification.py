"""Every snap-through of the shipped scenes verified (issue 13, point 3; ``events.verify_snaps``): on a coarse grid
each snap's landing is the first stable state past the fold on the equilibrium curve at the fold's frozen
dashpots (docs/numerics.md, how a snap is verified), or, where that curve has none, the end of a descent from
the fold that never raises the potential. The verdict is in the event's data, the archive and ``dedae info``.

The scenes that snap at 40 cells (fig07_relax_fixed_vc500/1000/2000, fig07_relax_pressure_p080,
fig09_constant_phi011_vc525 and fig12_ramp_K05_vc525 do not; default.yaml is fig09_constant_phi012_vc275 at 100
cells). The ramp fig15_ramp_K1_vc275 snaps a second time at 40 cells just before the slack state (V 7.8677 ->
7.8723, a fold of the coarse grid's equilibrium that 60 and 80 cells do not have); that snap is verified too."""

import pytest
import yaml

from dedae.io import archive
from dedae.io.config import load_config
from dedae.static.snapcheck import landing_tolerance
from dedae.studies.job import run_config
from support import config_path

CELLS = 40


def _run(name, verify=True, cells=CELLS):
    cfg = yaml.safe_load(open(config_path(name)))
    cfg.setdefault("numerics", {}).update({"cells": cells, "extrapolation": "none"})  # the snaps of one grid
    cfg.setdefault("events", {})["verify_snaps"] = verify
    return run_config(load_config(cfg))


def _path_snaps(res):
    return [e for e in res.events if e.kind == "snap_through" and e.data.get("stage") is None]


def assert_every_snap_verified(name):
    res = _run(name)
    snaps = _path_snaps(res)
    assert snaps, f"{name} does not snap at {CELLS} cells"
    rtol = res.config.get("numerics.rtol")
    for e in snaps:
        d = e.data
        assert d["verified"] is True, f"{name} at t = {e.t}, phi = {e.phi}: {d['verify_detail']}"
        assert d["verify_potential_drop"] > 0
        # the check takes both potentials at the landing's dashpots and voltage, the event G_before at the fold's
        # on a quasi-static path (2e-7 lower in phi: 2.3e-6 of the drop on fig. 12's path)
        assert d["verify_potential_drop"] == pytest.approx(d["G_before"] - d["G_after"], rel=1e-4)
        assert d["verify_landing_dV"] <= landing_tolerance(rtol) * max(1.0, d["V_after"])
        if d["verify_method"] == "curve":  # at the fold's dashpots and voltage: a hair from the landing
            assert d["verify_curve_V"] == pytest.approx(d["V_after"], rel=1e-4)
            assert abs(d["verify_curve_V"] - d["V_before"]) > 0.1 * abs(d["V_after"] - d["V_before"])
        else:
            assert d["verify_method"] == "descent" and d["verify_curve_V"] is None
    return res


@pytest.mark.parametrize("name", ["fig07_relax_fixed_vc5000", "fig12_quasistatic_vc525"])
def test_every_snap_of_a_shipped_scene_is_verified(name):
    """A relaxation at phi = 0 (fig. 7b: the voltage is no parameter there) and a quasi-static voltage path."""
    assert_every_snap_verified(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["fig07_relax_pressure", "fig09_constant_phi011_vc275",
                                  "fig09_constant_phi012_vc275", "fig09_constant_phi012_vc525",
                                  "fig12_ramp_K1_vc525", "fig15_quasistatic_vc275", "fig15_ramp_K05_vc275",
                                  "fig15_ramp_K1_vc275"])
def test_every_snap_of_a_shipped_scene_is_verified_slow(name):
    assert_every_snap_verified(name)


def test_the_verdict_is_in_the_archive_and_in_dedae_info(tmp_path, capsys):
    from dedae import cli

    res = _run("fig12_quasistatic_vc525")
    path = archive.write(res, tmp_path / "qs.h5", config=res.config)
    (snap,) = [e for e in archive.info(path)["events"] if e["kind"] == "snap_through"]
    assert snap["verified"] is True and snap["verify_method"] == "curve"
    assert snap["verify_curve_V"] == pytest.approx(snap["V_after"], rel=1e-4)
    assert cli.main(["info", str(path)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if "snap_through" in x)
    assert "verified = yes" in line and "verify_method = curve" in line


def test_snaps_are_not_verified_by_default():
    """The check costs a continuation per snap: off unless asked for."""
    res = _run("fig12_quasistatic_vc525", verify=False, cells=20)
    (snap,) = _path_snaps(res)
    assert not any(k.startswith("verif") for k in snap.data)



def _perturbed(mem, q, factor):
    """q with every height scaled by ``factor``: a state at another volume, no equilibrium."""
    x, z = mem.grid.split(q)
    return mem.grid.join(x, factor * z)


def test_a_wrong_landing_is_recorded_as_not_verified(monkeypatch):
    """The check fails inside a run and the event says so: a quasi-static path's check handed the landing moved
    to a 1% higher balloon (another volume) finds the real landing on the curve instead."""
    import dataclasses

    import dedae.analyses.quasistatic as quasistatic

    check = quasistatic.verify_voltage_snap

    def moved(problem, snap, **kw):
        return check(problem, dataclasses.replace(snap, after=_perturbed(problem.membrane, snap.after, 1.01)), **kw)

    monkeypatch.setattr(quasistatic, "verify_voltage_snap", moved)
    (snap,) = _path_snaps(_run("fig12_quasistatic_vc525", cells=20))
    d = snap.data
    assert d["verified"] is False and d["verify_method"] == "curve"
    assert d["verify_curve_V"] == pytest.approx(d["V_after"], rel=1e-4)  # the run's own (real) landing
    assert d["verify_landing_dV"] > 5e-3 * d["V_after"]


@pytest.mark.slow
def test_a_landing_on_the_branch_it_left_is_recorded_as_not_verified(monkeypatch):
    """fig. 7b's transient check handed the fold state itself as the landing (the state of the branch the run was
    on, no jump): not the next stable state past the fold, and no fall of G."""
    import dedae.analyses.transient as transient

    check = transient.verify_snap

    def stays(fold, q_fold, landed, q_landing, direction=None, **kw):
        return check(fold, q_fold, landed, q_fold, direction, **kw)

    monkeypatch.setattr(transient, "verify_snap", stays)
    (snap,) = _path_snaps(_run("fig07_relax_fixed_vc5000"))
    d = snap.data
    assert d["verified"] is False and d["verify_method"] == "curve"
    assert d["verify_curve_V"] == pytest.approx(d["V_after"], rel=1e-4)
    assert abs(d["verify_potential_drop"]) < 1e-12 * abs(d["G_before"])
