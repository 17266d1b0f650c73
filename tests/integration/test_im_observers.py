"""Seed 001's IM observers on seed 000's rig (issue 6): the ``im_observer`` node beside the
sensorless IRFOC. Findings from composed runs; the node as a real process in a graph gives
the composed samples."""

import numpy as np
import pytest

from drive_rig import scenarios
from drive_rig.analysis import analyse
from drive_rig.bagio import compare_recordings, read_bag
from drive_rig.experiment import run_composed
from drive_rig.graph import run_graph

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
    g = run_graph(sc, tmp_path / "graph", log_dir=tmp_path / "logs", timeout=300)
    assert "recorder: complete" in g.recorder_report, g.recorder_report
    rec = read_bag(tmp_path / "graph")
    assert rec.has("rotor_flux_estimate") and rec.has("mras_estimate")
    run_composed(sc, tmp_path / "composed")
    report = compare_recordings(rec, read_bag(tmp_path / "composed"),
                                [("rotor_flux_estimate", "x"), ("rotor_flux_estimate", "z"),
                                 ("mras_estimate", "x"), ("shaft", "velocity")], tolerance=1e-12)
    assert report.ok, str(report)
