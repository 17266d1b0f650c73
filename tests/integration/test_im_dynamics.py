"""Seed 000 sections VI.C-D (Figs. 11-13) on the induction-motor rig, shortened runs.

``im_load_step``: the bank turned up to rated torque over 0.4 s, held, switched off; the
load-torque adaptation converges (measured and simulated ``i_q`` agree, Fig. 13), the error
is largest at the sudden release; the rig's lead adaptation with load feed-forward cuts that
peak to a fraction of the slow PI's. ``im_acceleration``: the three variants of Fig. 11 track the 1.3 s ramp.
All composed; assertions on the recordings' findings (``drive_rig.im_analysis``).
"""

import pytest

from drive_rig.experiment import run_experiment

pytestmark = pytest.mark.integration

SHORT = {"t_on": 1.0, "t_rise": 0.4, "t_off": 1.8, "duration": 2.3}


def _run(name, params, tmp):
    res = run_experiment(name, params, mode="composed", out=tmp, plot=False, progress=False)
    return res.findings["metrics"][name]


@pytest.fixture(scope="module")
def load_steps(tmp_path_factory):
    base = tmp_path_factory.mktemp("im_load_step")
    return {a: _run("im_load_step", {**SHORT, "adaptation": a}, base / a) for a in ("lead", "pi")}


def test_load_torque_adaptation_converges_and_iq_estimate_follows(load_steps):
    for d in load_steps.values():
        assert d["T_L_est_held"] == pytest.approx(d["T_load_held"], rel=0.02)
        assert d["iq_sim_held"] == pytest.approx(d["iq_meas_held"], abs=0.02)
        assert d["iq_meas_held"] > 2.0                 # rated torque needs ~2.6 A of i_q


def test_error_largest_at_release_and_recovers(load_steps):
    for d in load_steps.values():
        assert d["max_error_release_rpm"] > d["max_error_on_rpm"]
        assert d["recovery_2rpm_s"] < SHORT["duration"] - SHORT["t_off"]


def test_lead_adaptation_cuts_the_release_peak(load_steps):
    lead, pi = load_steps["lead"], load_steps["pi"]
    assert lead["max_error_release_rpm"] < 40.0 < 120.0 < pi["max_error_release_rpm"]
    assert lead["max_error_on_rpm"] < pi["max_error_on_rpm"]


def test_acceleration_variants_track_the_ramp(tmp_path):
    d = {v: _run("im_acceleration", {"variant": v, "duration": 2.0}, tmp_path / v)
         for v in ("full", "no_deep_bar", "no_static_friction")}
    for v, m in d.items():
        assert m["rms_error_ramp_rpm"] < 15.0, v
        assert m["max_error_after_rpm"] < 30.0, v
    # on this rig the ramp's slip frequency stays a few Hz (Rr/Rdc < 1.001) and the
    # accelerating torque is ~4 x the breakaway torque: the variants differ little
    assert abs(d["no_deep_bar"]["rms_error_ramp_rpm"] - d["full"]["rms_error_ramp_rpm"]) < 0.5
    assert abs(d["no_static_friction"]["rms_error_ramp_rpm"] - d["full"]["rms_error_ramp_rpm"]) < 0.5
