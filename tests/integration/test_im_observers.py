"""Seed 001's IM observers on seed 000's rig (issue 6): the ``im_observer`` node beside the
sensorless IRFOC. Findings from composed runs; the node as a real process in a graph gives
the composed samples. Issue 6 (seed 001 Fig. 9-15): the IRFOC's speed loop closed on the
MRAS speed, and the persistent-excitation result (9.27)-(9.31) with a d-axis PRBS."""

import numpy as np
import pytest

from drive_rig import scenarios
from drive_rig.analysis import analyse
from drive_rig.bagio import compare_recordings, read_bag
from drive_rig.experiment import run_composed
from drive_rig.graph import run_graph
from tests.rigcli import HANG_S

EPS = 0.3


def _metrics(tmp_path, name, **kw):
    sc = scenarios.make("im_observers", duration=1.0, **kw)
    run_composed(sc, tmp_path / name)
    return analyse(sc, tmp_path / name)["metrics"]["im_observers"]


@pytest.mark.slow
def test_skew_observer_is_less_sensitive_to_rotor_resistance_than_the_current_model(tmp_path):
    detuned = 1.0 / (1.0 + EPS)     # the plant's rotor resistance 30 % above the observers'
    cm_tuned = _metrics(tmp_path, "cm", design="current_model")
    cm_det = _metrics(tmp_path, "cmd", design="current_model", Rr_factor=detuned)
    sk_tuned = _metrics(tmp_path, "sk", design="skew", W=3.0)
    sk_det = _metrics(tmp_path, "skd", design="skew", W=3.0, Rr_factor=detuned)
    # tuned, both give the same flux (within the current model's ripple)
    assert sk_tuned["flux_mean"] == pytest.approx(cm_tuned["flux_mean"], rel=0.01)
    cm_shift = abs(cm_det["flux_mean"] / cm_tuned["flux_mean"] - 1)
    sk_shift = abs(sk_det["flux_mean"] / sk_tuned["flux_mean"] - 1)
    assert cm_shift > 0.04                 # the current model loses ~6 % of the flux
    assert sk_shift < 0.25 * cm_shift      # the skew-symmetric placement keeps it
    # MRAS, no speed sensor: tuned within 0.5 % rms; a 30 % Rr error biases it upwards
    assert sk_tuned["mras_rms_error"] < 0.005 * sk_tuned["speed"]
    assert abs(sk_tuned["mras_mean_error"]) < 0.1
    assert sk_det["mras_mean_error"] > 0.3


@pytest.mark.integration
def test_im_observer_node_in_the_graph_gives_the_composed_samples(tmp_path):
    sc = scenarios.make("im_observers", duration=0.3)
    g = run_graph(sc, tmp_path / "graph", log_dir=tmp_path / "logs", timeout=HANG_S)
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    rec = read_bag(tmp_path / "graph")
    assert rec.has("rotor_flux_estimate") and rec.has("mras_estimate")
    run_composed(sc, tmp_path / "composed")
    report = compare_recordings(rec, read_bag(tmp_path / "composed"),
                                [("rotor_flux_estimate", "x"), ("rotor_flux_estimate", "z"),
                                 ("mras_estimate", "x"), ("shaft", "velocity")], tolerance=1e-12)
    assert report.ok, str(report)


@pytest.mark.slow
def test_speed_loop_closed_on_the_mras_carries_its_rotor_resistance_bias_into_the_speed(tmp_path):
    """Closed on the MRAS (lag 1) the tuned drive holds the reference like seed 000's
    simulated-motor loop; with the observer's Rr 30 % low the MRAS over-estimates the speed and
    the loop closed on it runs the rotor slower by that bias, while the simulated motor's loop
    (which the MRAS does not enter) keeps the speed."""
    detuned = 1.0 / (1.0 + EPS)
    tuned = _metrics(tmp_path, "mt", speed_source="mras")
    sim = _metrics(tmp_path, "sd", Rr_factor=detuned)
    mras = _metrics(tmp_path, "md", Rr_factor=detuned, speed_source="mras")
    assert abs(tuned["speed_mean_error"]) < 0.1 and tuned["mras_rms_error"] < 0.005 * tuned["speed"]
    assert abs(sim["speed_mean_error"]) < 0.1 and sim["mras_mean_error"] > 0.4
    assert mras["speed_mean_error"] < -0.4
    # the loop holds the MRAS speed at the reference (settling still in the 0.2 s window)
    assert mras["speed_mean_error"] == pytest.approx(-mras["mras_mean_error"], rel=0.25)


@pytest.mark.slow
def test_rotor_resistance_converges_only_with_the_d_axis_prbs(tmp_path):
    """Seed 001 (9.27)-(9.31) on the rig: speed loop on the MRAS, its Rr 30 % low, adapted from
    1 s (after the start-up transient); ideal plant rotor (true Rr = the file's). Constant
    flux: Rr stays where it started; a +-1.5 A PRBS on i_d* (50 ms): it converges."""
    kw = dict(duration=3.0, Rr_factor=1.0 / (1.0 + EPS), speed_source="mras", adapt_Rr=True,
              adapt_Rr_from=1.0, ideal_rotor=True)
    sc_off = scenarios.make("im_observers", **kw)
    sc_on = scenarios.make("im_observers", prbs_amplitude=1.5, prbs_period=0.05, **kw)
    off, on = {}, {}
    for sc, m, name in ((sc_off, off, "off"), (sc_on, on, "on")):
        run_composed(sc, tmp_path / name)
        m.update(analyse(sc, tmp_path / name)["metrics"]["im_observers"])
    start = 1.0 / (1.0 + EPS)
    for m in (off, on):
        assert m["Rr_at_adapt_start"] / m["Rr_file"] == pytest.approx(start, abs=0.01)
    assert abs(off["Rr_end_ratio"] - start) < 0.02, off          # not identifiable
    assert on["Rr_end_ratio"] > 0.93, on                         # 0.77 -> within 7 % in 2 s
    assert on["flux_ptp"] > 10 * off["flux_ptp"]


@pytest.mark.integration
def test_irfoc_on_the_mras_with_prbs_in_the_graph_gives_the_composed_samples(tmp_path):
    """The lag-1 mras_estimate input crosses the graph into the controller; the PRBS is the
    same sequence in both runs."""
    sc = scenarios.make("im_observers", duration=0.3, speed_source="mras", prbs_amplitude=1.0,
                        prbs_period=0.01, adapt_Rr=True)
    g = run_graph(sc, tmp_path / "graph", log_dir=tmp_path / "logs", timeout=HANG_S)
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    rec = read_bag(tmp_path / "graph")
    run_composed(sc, tmp_path / "composed")
    report = compare_recordings(rec, read_bag(tmp_path / "composed"),
                                [("mras_estimate", "x"), ("mras_estimate", "y"), ("current_reference", "x"),
                                 ("voltage_command", "x"), ("shaft", "velocity")], tolerance=1e-12)
    assert report.ok, str(report)
