"""Issue 4, experiment 1 (seed 003 Fig. 3): the Fourier-coefficient flux estimator node in
steady state at 50 rad/s under 20 % load converges to the plant's Psi_q0, Psi_q6 = 4 mVs and
Psi_q12 = 2 mVs; the graph run publishes every period and equals the composed run.

Measured (composed, default scenario, mean of the last 0.2 s of 1.5 s): Psi_q0 +0.05 %,
Psi_q6 -2.2 %, Psi_q12 +5.1 %, Psi_d6/Psi_d12 -36/-33 uVs (plant 0).
"""

import numpy as np
import pytest

from drive_rig import scenarios
from drive_rig.bagio import compare_recordings, read_bag
from drive_rig.experiment import run_composed, run_experiment
from drive_rig.graph import run_graph
from tests.rigcli import HANG_S

pytestmark = pytest.mark.integration


def test_flux_estimates_converge_to_the_plant_fig3(tmp_path):
    res = run_experiment("pmsm_flux_estimation", mode="composed", out=tmp_path / "flux",
                         plot=False, progress=False)
    m = res.findings["metrics"]["pmsm_flux"]["coefficients"]
    assert abs(m["Psi_q0"]["error_pct"]) < 1.0          # measured +0.05 %
    assert abs(m["Psi_q6"]["error_pct"]) < 10.0         # measured -2.2 %
    assert abs(m["Psi_q12"]["error_pct"]) < 10.0        # measured +5.1 %
    assert m["Psi_q6"]["true"] == pytest.approx(0.004, rel=1e-4)
    assert m["Psi_q12"]["true"] == pytest.approx(0.002, rel=1e-4)
    assert abs(m["Psi_d6"]["estimate"]) < 2e-4 and abs(m["Psi_d12"]["estimate"]) < 2e-4
    # it started away from the truth: 15 % low Psi_q0, zero harmonics
    assert m["Psi_q0"]["initial"] == pytest.approx(0.85 * m["Psi_q0"]["true"], rel=1e-3)
    assert m["Psi_q6"]["initial"] == 0.0


def test_flux_estimator_graph_publishes_every_period_and_matches_composed(tmp_path):
    sc = scenarios.make("pmsm_flux_estimation", duration=0.1)
    g = run_graph(sc, tmp_path / "graph", log_dir=tmp_path / "logs", timeout=HANG_S)
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    rec = read_bag(tmp_path / "graph")
    cur = rec.topic("phase_currents")
    for key in ("flux_coefficients_q", "flux_coefficients_d", "torque_estimate"):
        est = rec.topic(key)
        assert len(est.t) == len(cur.t) - 1 or len(est.t) == len(cur.t), (key, len(est.t), len(cur.t))
        assert np.all(np.diff(est.t) == pytest.approx(sc.nodes["plant"].config["dt"], rel=1e-6))
    run_composed(sc, tmp_path / "composed")
    report = compare_recordings(rec, read_bag(tmp_path / "composed"),
                                [("flux_coefficients_q", "x"), ("flux_coefficients_q", "y"),
                                 ("flux_coefficients_q", "z"), ("flux_coefficients_d", "x"),
                                 ("flux_coefficients_d", "y"), ("torque_estimate", "torque_z"),
                                 ("torque_estimate", "force_z"), ("phase_currents", "x")],
                                tolerance=1e-12)
    assert report.ok, str(report)
