"""Seed 002 consistency report: datasheet arithmetic and claims vs composed recordings."""

from __future__ import annotations

import math

import pytest

from drive_rig.cli import main as rig_main
from drive_rig.seed002_report import datasheet_checks, write_report


def test_datasheet_checks_report_the_sqrt3_and_the_no_load_speed():
    checks = {c.name.split(" [")[0].split(" (")[0]: c for c in datasheet_checks()}
    kk = checks["Kt / Ke"]
    assert not kk.consistent
    assert kk.seed_value == pytest.approx(math.sqrt(3), rel=1e-3)
    assert "sqrt(3)" in kk.explanation
    w = checks["no-load speed at V_r"]
    assert not w.consistent
    assert w.seed_value == pytest.approx(429.35, abs=0.01)       # 4100 r/min
    assert w.derived_value == pytest.approx(666.67, abs=0.05)    # eq. (3) at 360 V
    assert not checks["no-load current at V_r"].consistent       # 4.11 A vs 2.6 A
    assert checks["no-load current at V_r"].derived_value == pytest.approx(4.113, abs=0.005)
    assert not checks["no-load voltage balance R I0 + Ke w0"].consistent
    # the seed's own arithmetic of eq. (3) is right up to a 1e-4 slip
    assert [c for c in datasheet_checks() if c.name == "eq. (3) constant B R + Ke Kt"][0].consistent


@pytest.mark.slow
def test_report_checks_claims_against_recordings(tmp_path):
    """Two composed runs of 0.1 s (about 2-4 s of wall time on this machine)."""
    md, png, checks, rows = write_report(tmp_path, duration=0.1)
    by = {r["claim"]: r for r in rows}
    rise = by["open-loop rise time (10-90 %) [s]"]
    assert rise["verdict"] == "not supported"
    assert rise["recording"] == pytest.approx(rise["model"], rel=0.1)   # the rig reproduces eq. (3)
    assert rise["seed"] / rise["model"] > 30                              # 0.09 s claimed vs ~2 ms
    assert by["open-loop back-EMF [V]"]["verdict"] == "not supported"
    assert by["closed-loop back-EMF [V]"]["verdict"] == "supported"
    text = md.read_text()
    assert "1.7329" in text and "666.7 rad/s" in text and "not supported" in text
    assert png.stat().st_size > 10_000


def test_cli_rejects_an_unknown_report(capsys):
    with pytest.raises(SystemExit):
        rig_main(["report", "seed099"])
