"""Unit tests of the PMSM FOC (i_d = 0, speed loop) and its stage, and the closed PMSM rig loop."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from drive_control.irfoc import inverse_clarke, inverse_park
from drive_control.pmsm_foc import PMSMFOCConfig, PMSMFOCController
from drive_control.pmsm_foc_stage import PMSMFOCStage
from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine

DT = 1.0e-4
W_REF = 100.0
T_LOAD = 1.9                     # 20 % of the rated 9.5 N m


@pytest.fixture(scope="module")
def spec():
    return load_machine("grcar_pmac")


def _foc(spec, **kw):
    cfg = PMSMFOCConfig.for_machine(spec.parameters, V_dc=300.0, i_max=33.0, **kw)
    return PMSMFOCController(spec.parameters, cfg)


def _currents(i_d, i_q, theta_e):
    return inverse_clarke(*inverse_park(i_d, i_q, theta_e))


def test_design_and_feed_forward(spec):
    P = spec.parameters
    foc = _foc(spec, current_bw=3000.0, speed_bw=60.0)  # explicit design values
    c = foc.config
    assert c.Kp_d == pytest.approx(3000 * P.Ld) and c.Ki_q == pytest.approx(3000 * P.R)
    assert c.Kp_w == pytest.approx(P.J * 60 / (1.5 * P.p * P.psi_pm))
    # at the reference, zero error: the command is the decoupling + back-EMF feed-forward
    th_m, w = 0.3, 100.0
    th_e, we = P.p * th_m, P.p * w
    out = foc.compute_output(w, *_currents(0.0, 0.0, th_e), th_m, w, DT)
    assert out.i_d == pytest.approx(0.0, abs=1e-12) and out.i_q_ref == 0.0
    assert out.u_d == pytest.approx(0.0, abs=1e-12)
    assert out.u_q == pytest.approx(we * P.psi_pm)
    # voltage rotated with the mid-period angle
    va, vb, vc = _currents(out.u_d, out.u_q, th_e + 0.5 * we * DT)
    assert (out.v_a, out.v_b, out.v_c) == pytest.approx((va, vb, vc))
    foc.update(DT)
    with pytest.raises(InputError):
        foc.update(DT)
    # measured i_q enters the d-axis decoupling
    out = foc.compute_output(w, *_currents(0.0, 5.0, th_e), th_m, w, DT)
    assert out.u_d == pytest.approx(-we * P.Lq * 5.0 + c.Kp_d * 0.0, abs=1e-9)


def test_limits_and_anti_windup(spec):
    foc = _foc(spec)
    out = foc.compute_output(300.0, 0.0, 0.0, 0.0, 0.0, 0.0, DT, i_q_limit=10.0)
    assert out.i_q_ref == 10.0 and out.T_ref == pytest.approx(10.0 * foc.kt)
    out = foc.compute_output(300.0, 0.0, 0.0, 0.0, 0.0, 0.0, DT)
    assert out.i_q_ref == 33.0
    for _ in range(2000):                  # large error held: the integrators stay bounded
        out = foc.compute_output(300.0, 0.0, 0.0, 0.0, 0.0, 0.0, DT, i_q_limit=10.0)
        foc.update(DT)
    assert math.hypot(out.u_d, out.u_q) == pytest.approx(300.0 / math.sqrt(3.0))
    assert out.voltage_limited
    assert abs(foc.speed_pi.integral) <= 10.0 + 1e-9
    assert abs(foc.q_pi.integral) < 2.0 * 300.0 / math.sqrt(3.0)
    with pytest.raises(InputError, match="i_b"):
        foc.compute_output(0.0, 0.0, math.nan, 0.0, 0.0, 0.0, DT)
    with pytest.raises(InputError, match="theta_m"):
        foc.compute_output(0.0, 0.0, 0.0, 0.0, math.inf, 0.0, DT)
    with pytest.raises(ParameterError):
        PMSMFOCConfig.for_machine(spec.parameters, V_dc=300.0, i_max=33.0, speed_bw=-1.0)
    with pytest.raises(ParameterError):
        PMSMFOCConfig.for_machine(spec.parameters, V_dc=300.0, i_max=33.0, nonsense=1.0)


def test_stage_disable_fault_and_outputs():
    stage = PMSMFOCStage({"dt": DT, "gains": '{"speed_bw": 50.0}'})
    assert stage.foc_config.i_max == pytest.approx(2 * 16.545)
    cur = {"x": 0.0, "y": 0.0, "z": 0.0}
    shaft = {"position": 0.0, "velocity": 0.0, "effort": None}
    ref = {"position": None, "velocity": 50.0, "effort": None}
    out = stage.step(0, 0, {"phase_currents": cur, "shaft": shaft, "speed_reference": ref,
                            "protection_limits": None})
    assert set(out) == {"voltage_command", "current_reference"}
    assert out["current_reference"]["x"] == 0.0 and out["current_reference"]["y"] > 0.0
    assert out["current_reference"]["z"] == pytest.approx(stage.core.kt * out["current_reference"]["y"])
    out = stage.step(1, DT, {"phase_currents": cur, "shaft": shaft, "speed_reference": ref,
                             "protection_limits": {"x": 2.0, "y": 1.0, "z": 0.0}})
    assert out["current_reference"]["y"] == 2.0
    out = stage.step(2, 2 * DT, {"phase_currents": cur, "shaft": shaft, "speed_reference": ref,
                                 "protection_limits": {"x": 2.0, "y": 0.0, "z": 0.0}})
    assert out["voltage_command"] == {"x": 0.0, "y": 0.0, "z": 0.0}
    assert stage.core.speed_pi.integral == 0.0
    out = stage.step(3, 3 * DT, {"phase_currents": {"x": math.nan, "y": 0.0, "z": 0.0}, "shaft": shaft,
                                 "speed_reference": ref, "protection_limits": None})
    assert math.isnan(out["voltage_command"]["x"]) and len(stage.faults) == 1
    out = stage.step(4, 4 * DT, {"phase_currents": cur, "shaft": None, "speed_reference": ref,
                                 "protection_limits": None})
    assert math.isnan(out["voltage_command"]["x"]) and "shaft" in stage.faults[-1]
    assert [i.key for i in PMSMFOCStage({"dt": DT, "use_protection": False}).inputs_used()] == \
        ["phase_currents", "shaft", "speed_reference"]
    with pytest.raises(ParameterError):
        PMSMFOCStage({"dt": DT, "machine": "aeg_eam90sy4"})


def test_stage_sensorless_angle_source_lag1_initial_value_and_lost_estimate():
    """angle_source = current_model: theta_e and omega^ from the estimate of t_{k-1} (advanced
    by p omega^ dt), the estimator's initial value at k = 0, the shaft not used, a lost
    estimate a fault (NaN command)."""
    stage = PMSMFOCStage({"dt": DT, "angle_source": "current_model", "estimate_theta0": 0.4,
                          "use_protection": False})
    assert [i.key for i in stage.inputs_used()] == ["phase_currents", "speed_reference",
                                                    "sensorless_current_model"]
    assert {i.key: i.lag for i in stage.INPUTS}["sensorless_current_model"] == 1
    cur = {"x": 0.0, "y": 0.0, "z": 0.0}
    ref = {"position": None, "velocity": 50.0, "effort": None}
    stage.step(0, 0, {"phase_currents": cur, "speed_reference": ref})
    p = stage.spec.parameters.p
    assert stage.last_output.theta_e == pytest.approx(0.4) and stage.last_output.omega_m == 0.0
    est = {"x": 1.0, "y": 20.0, "z": 0.0}
    stage.step(1, stage.dt_ns, {"phase_currents": cur, "speed_reference": ref, "sensorless_current_model": est})
    assert stage.last_output.theta_e == pytest.approx(1.0 + p * 20.0 * DT)
    assert stage.last_output.omega_m == 20.0
    # the encoder is ignored: a shaft message changes nothing
    a = stage.step(2, 2 * stage.dt_ns, {"phase_currents": cur, "speed_reference": ref,
                                        "sensorless_current_model": est,
                                        "shaft": {"position": 3.0, "velocity": 99.0, "effort": None}})
    assert stage.last_output.theta_e == pytest.approx(1.0 + p * 20.0 * DT)
    out = stage.step(3, 3 * stage.dt_ns, {"phase_currents": cur, "speed_reference": ref})
    assert math.isnan(out["voltage_command"]["x"]) and "sensorless_current_model" in stage.faults[-1]
    assert stage.core.speed_pi.integral == 0.0 and math.isfinite(a["voltage_command"]["x"])
    with pytest.raises(ParameterError, match="angle_source"):
        PMSMFOCStage({"dt": DT, "angle_source": "hall"})
    with pytest.raises(ParameterError, match="cogging_compensation"):
        PMSMFOCStage({"dt": DT, "angle_source": "voltage_model", "cogging_compensation": True})


# ------------------------------------------------------------------ closed loop (composed)

DURATION = 0.5
T_STEP = 0.02


def _closed_loop(effects: bool):
    from drive_plant.pmsm_plant_stage import PMSMPlantStage
    from drive_protection.supervisor_stage import SupervisorStage
    from drive_rig.composed import ComposedRun
    from drive_rig.scenario_stage import ScenarioStage

    class TruthPlant(PMSMPlantStage):
        """The plant stage, also logging the true speed and air-gap torque each period."""

        def step(self, k, t_ns, inputs):
            out = super().step(k, t_ns, inputs)
            tr = self.plant.truth()
            self.log.append((tr.t_ns * 1e-9, tr.omega_m, tr.T_e + tr.T_cog))
            return out

    plant = TruthPlant({"dt": DT, "harmonics": effects, "cogging": effects})
    plant.log = []
    foc = PMSMFOCStage({"dt": DT})
    scen = ScenarioStage({"dt": DT,
                          "speed_profile": json.dumps({"kind": "step", "t0": T_STEP, "before": 0.0,
                                                       "after": W_REF}),
                          "load_profile": json.dumps({"kind": "constant", "value": T_LOAD})})
    sup = SupervisorStage({"dt": DT, "machine": "grcar_pmac"})
    topics = {}
    ComposedRun([plant, foc, scen, sup]).run(
        DURATION, sink=lambda key, t, v: topics.setdefault(key, []).append((t, v)))
    return np.array(plant.log), topics, foc, plant


@pytest.fixture(scope="module")
def loops():
    return {on: _closed_loop(on) for on in (True, False)}


def test_closed_loop_reaches_reference(loops):
    for on, (log, topics, foc, plant) in loops.items():
        assert foc.faults == [] and plant.refusals == []
        assert min(v["y"] for _, v in topics["protection_limits"]) == 1.0      # never tripped
        t, w = log[:, 0], log[:, 1]
        final = w[t > 0.3]
        assert abs(final.mean() - W_REF) < 0.01 * W_REF, on
        assert np.all(np.abs(final - W_REF) < 0.01 * W_REF), on
        # topic level: measured speed and the torque reference carry the load
        shaft = [(ts, v["velocity"]) for ts, v in topics["shaft"] if ts > 0.3e9]
        assert abs(np.mean([v for _, v in shaft]) - W_REF) < 0.01 * W_REF
        T_ref = np.mean([v["z"] for ts, v in topics["current_reference"] if ts > 0.3e9])
        assert T_ref == pytest.approx(T_LOAD + 0.1, abs=0.15)    # + friction and iron-loss drag
        i_d_ref = [v["x"] for _, v in topics["current_reference"]]
        assert max(abs(x) for x in i_d_ref) == 0.0
        # before the step the speed loop holds the shaft against the load applied at t = 0:
        # the 1.9 N m step turns it backwards at T_L/J = 1190 rad/s^2 until i_q builds up
        # (speed crossover 120 rad/s), a dip of about -7 rad/s
        pre = w[t < T_STEP]
        assert pre.min() > -10.0 and pre[-1] - pre[-20] > -0.05     # bounded, no longer falling
        # voltage commands stamped like the measurements
        assert [ts for ts, _ in topics["voltage_command"]][:3] == [0, 100_000, 200_000]


def _ripple_order(t, w, order):
    """Amplitude of the speed at ``order`` per mechanical revolution (at 100 rad/s)."""
    f = order * W_REF / (2 * math.pi)
    x = (w - w.mean()) * np.hanning(len(w))
    z = np.sum(x * np.exp(-2j * math.pi * f * t))
    return 2 * abs(z) / np.sum(np.hanning(len(w)))


def test_cogging_and_harmonics_cause_speed_and_torque_ripple(loops):
    res = {}
    for on, (log, _, _, _) in loops.items():
        sel = log[:, 0] > 0.3
        t, w, T = log[sel, 0], log[sel, 1], log[sel, 2]
        w = w - np.polyval(np.polyfit(t, w, 2), t)       # remove the slow settling tail
        res[on] = {"w_std": w.std(), "T_std": T.std(), "w24": _ripple_order(t, w, 24),
                   "w48": _ripple_order(t, w, 48)}
    on, off = res[True], res[False]
    # torque ripple: cogging (0.19 N m at 24/rev, 0.095 at 48/rev) + the 6th/12th EMF harmonics
    # (off: what remains is the encoder-quantisation noise of the speed loop, ~0.05 N m rms)
    assert on["T_std"] > 2.5 * off["T_std"] and on["T_std"] > 0.1
    # speed ripple: measurably larger, and it sits at the cogging / 6th-harmonic order 24 per rev
    assert on["w_std"] > 2.5 * off["w_std"]
    assert on["w24"] > 3 * off["w24"] and on["w24"] > 0.03
    # open-loop estimate of the 24th-order speed ripple: dT / (J omega) at 382 Hz
    assert on["w24"] == pytest.approx(0.27 / (0.0016 * 24 * W_REF), rel=0.5)
