"""Issue 4, experiments 2-4 (seed 003 Figs. 4, 2, 5): pulsating-torque reduction on the PMSM rig.

Each experiment runs composed with and without compensation (shortened where the default
scenario is long); the assertions are on the findings :mod:`drive_rig.pmsm_analysis`
computes from the recordings. One graph run puts the compensated controller (feedback-
linearising q axis fed by the flux-estimator node over its topics at lag 1, plus the adaptive
cogging compensation) in real node processes and checks it equals the composed run.

Measured with the default scenarios (docs/pmsm.md): exp 2 at 5 rad/s, speed ripple 0.255 ->
0.0033 rad/s rms, air-gap torque ripple 0.056 -> 0.0016 N m rms; exp 3 24/rev speed
oscillation 0.91 -> 0.003 rad/s at 4 rad/s, 0.16 -> 0.11 at 32 rad/s; exp 4 no significant bin
amplified (largest gain 0.09 torque, 0.10 speed).
"""

import numpy as np
import pytest

from drive_core.pmsm_params import torque_constant
from drive_core.machines import load_machine
from drive_rig import scenarios
from drive_rig.bagio import compare_recordings, read_bag
from drive_rig.experiment import run_composed, run_experiment
from drive_rig.graph import run_graph
from drive_rig.pmsm_analysis import analyse_bag, compare_cogging, compare_ripple, compare_spectra
from tests.rigcli import HANG_S

pytestmark = pytest.mark.integration


def _pair(tmp_path_factory, name, key, values, **params):
    base = tmp_path_factory.mktemp(name)
    bags = {}
    for v in values:
        res = run_experiment(name, {key: v, **params}, mode="composed", out=base / f"{key}_{v}",
                             plot=False, progress=False)
        assert res.ok, res.findings["lines"]
        bags[v] = res.bag
    return bags


@pytest.fixture(scope="module")
def ripple(tmp_path_factory):
    bags = _pair(tmp_path_factory, "pmsm_ripple_compensation", "torque_control",
                 ("classical", "feedback_linearising"), duration=1.0, window=0.4)
    return compare_ripple(bags["classical"], bags["feedback_linearising"])


def test_exp2_feedback_linearising_control_removes_the_flux_harmonic_ripple_fig4(ripple):
    P = load_machine("grcar_pmac").parameters
    a, b = ripple["without"], ripple["with"]
    T_a = a["air-gap torque (torque sensor)"]
    # classical: the ripple c i_q Psi_q6 at 24/rev (6th electrical) on the shaft, of which the
    # speed loop's reaction removes a part; it shows in the estimate (13) and in the speed
    i_q = T_a["mean"] / torque_constant(P)
    assert 0.5 * 6 * 0.004 * i_q < T_a["A24"] < 1.1 * 6 * 0.004 * i_q
    assert a["estimated torque (13)"]["A24"] == pytest.approx(T_a["A24"], rel=0.2)
    assert a["speed"]["A24"] > 0.2
    # proposed: torque and speed ripple down by more than an order of magnitude
    for name in ("air-gap torque (torque sensor)", "estimated torque (13)", "speed"):
        assert ripple["ratio"][name]["std"] < 0.1, name
        assert ripple["ratio"][name]["A24"] < 0.05 and ripple["ratio"][name]["A48"] < 0.1, name
    # same mean torque and speed (the PI speed controller is the same in both cases)
    assert b["speed"]["mean"] == pytest.approx(5.0, abs=0.02)
    assert b["air-gap torque (torque sensor)"]["mean"] == pytest.approx(T_a["mean"], abs=0.02)
    # the estimator the law relies on has found the plant's harmonics (4 mVs, 2 mVs)
    assert b["flux_estimate"]["Psi_q6"] == pytest.approx(0.004, rel=0.1)
    assert b["flux_estimate"]["Psi_q12"] == pytest.approx(0.002, rel=0.15)


@pytest.fixture(scope="module")
def cogging(tmp_path_factory):
    bags = _pair(tmp_path_factory, "pmsm_cogging_compensation", "compensation", (False, True),
                 speeds=[4.0, 32.0], plateau=1.0)
    return compare_cogging(bags[False], bags[True])


def test_exp3_adaptive_compensation_reduces_the_cogging_oscillation_at_low_speed_fig2(cogging):
    low, high = cogging["plateaus"]
    assert low["speed"] == 4.0 and high["speed"] == 32.0
    # uncompensated: the cogging shakes the shaft at 24/rev, less at higher speed (inertia)
    assert low["without"]["A24"] > 0.5
    assert high["without"]["A24"] < 0.3 * low["without"]["A24"]
    # compensated: substantially reduced at low speed ...
    assert low["ratio_A24"] < 0.15 and low["ratio_std"] < 0.2
    # ... and "more and more reduced" effect as the speed rises (weighting exp(-|w|/20))
    assert high["ratio_A24"] > 3 * low["ratio_A24"]
    assert high["with"]["A24"] <= high["without"]["A24"]


@pytest.fixture(scope="module")
def spectra(tmp_path_factory):
    bags = _pair(tmp_path_factory, "pmsm_spectra", "compensation", (False, True), duration=1.6, window=1.0)
    return compare_spectra(bags[False], bags[True])


def test_exp4_compensation_amplifies_no_frequency_fig5(spectra):
    for name in ("estimated torque", "speed"):
        d = spectra[name]
        assert d["amplified"] == [], (name, d["amplified"][:5])
        assert d["max_gain"] < 0.5, name
        assert d["peak_with"] < 0.05 * d["peak_without"], name
        assert d["noise_ratio"] < 1.5, name       # the noise floor is not raised either


def test_compensated_controller_as_nodes_with_the_estimator_over_topics(tmp_path):
    """The controller node waits for the estimator node's coefficients of the previous period;
    the graph gives the composed run's samples (bit for bit up to 1e-12)."""
    sc = scenarios.make("pmsm_spectra", compensation=True, cogging=True, duration=0.08)
    ctrl = sc.nodes["controller"].config
    assert ctrl["torque_control"] == "feedback_linearising" and ctrl["cogging_compensation"]
    g = run_graph(sc, tmp_path / "graph", log_dir=tmp_path / "logs", timeout=HANG_S)
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    rec = read_bag(tmp_path / "graph")
    cur, q = rec.topic("phase_currents"), rec.topic("flux_coefficients_q")
    assert len(q.t) >= len(cur.t) - 1
    run_composed(sc, tmp_path / "composed")
    comp = read_bag(tmp_path / "composed")
    report = compare_recordings(rec, comp,
                                [("voltage_command", "x"), ("voltage_command", "y"),
                                 ("current_reference", "y"), ("current_reference", "z"),
                                 ("flux_coefficients_q", "y"), ("torque_estimate", "torque_z"),
                                 ("shaft", "velocity"), ("shaft", "effort")],
                                tolerance=1e-12)
    assert report.ok, str(report)
    # the law used the estimates: its current reference is t_ref / (c Psi^_q(theta_e)), not t_ref / k_t
    cr = comp.topic("current_reference")
    kt = torque_constant(load_machine("grcar_pmac").parameters)
    assert np.max(np.abs(cr.y - cr.z / kt)) > 1e-3


@pytest.fixture(scope="module")
def heating(tmp_path_factory):
    bags = _pair(tmp_path_factory, "pmsm_torque_constant_heating", "identified", (False, True),
                 duration=2.0, thermal_speedup=2000.0)     # 67 min of heating in 2 s
    return {k: analyse_bag(b)[2]["metrics"]["pmsm_kt_heating"] for k, b in bags.items()}


def test_exp6_identified_torque_constant_holds_the_torque_under_magnet_heating_fig9_6(heating):
    nominal, identified = heating[False], heating[True]
    # the magnets heat by tens of kelvin; with the nominal K_t the torque falls with the flux
    # (alpha_pm = -0.1 %/K): Fig. 9-6b
    dT = nominal["last"]["T_magnet"] - nominal["first"]["T_magnet"]
    assert dT > 25.0
    drop = nominal["last"]["error_pct"] - nominal["first"]["error_pct"]
    assert drop == pytest.approx(-0.1 * dT, rel=0.15)
    assert nominal["last"]["error_pct"] < -3.0
    # with the identified K_t (3/2 p Psi^_q0 of the estimator node) the torque holds: Fig. 9-6c,
    # "maintained constant with an accuracy of less than 1 %"
    assert identified["max_abs_error_pct"] < 1.0
    assert identified["last"]["Psi_q0_hat"] == pytest.approx(identified["last"]["Psi_q0_true"], rel=0.01)
