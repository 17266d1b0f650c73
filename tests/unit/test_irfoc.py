"""Sensorless IRFOC with the simulated motor (seed 000 §II): unit and closed-loop tests.

The plant here is a compact exact induction-machine model written in this file (the
T-circuit in the stationary frame with stator and rotor flux linkages as states, RK4 with
four substeps per control period, Karnopp stick/slip friction, ideal voltage source holding
the commanded alpha-beta voltage over the period), so the controller tests do not depend on
``drive_plant``. Machine: the rig's AEG eAM 90SY 4Ex-class set (1 kW, 4 poles, 400 V,
6.7 N m rated; ``drive_core/machines/aeg_eam90sy4.yaml``). Control period 200 us.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_control.irfoc import (IRFOCConfig, IRFOCController, SimulatedMotor, SimulatedMotorState,
                                 clarke, flux_reference, inverse_clarke, inverse_park,
                                 limit_voltage, limit_voltage_hexagon, line_voltages, park)
from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from tests.exact_im import ExactIM

SPEC = load_machine("aeg_eam90sy4")
P = SPEC.parameters
DT = 2e-4
RPM = math.pi / 30.0
IMR_RATED = 2.2          # A: psi_r rated / Lm (0.92 V s / 0.42 H at 230.9 V, 50 Hz)
T_HALF = 0.5 * SPEC.rated.T  # 3.35 N m
W_REF = 1000.0 * RPM


COLS = ("t", "w", "w_est", "T_L_est", "T_L", "imr", "imr_ref", "i_d_ref", "i_q_ref",
        "i_q_meas", "i_q_sim", "T_e", "speed_int", "u_d", "u_q", "vlim")


def make(ctrl_params=P, **over):
    cfg = IRFOCConfig.for_machine(ctrl_params, imr_rated=IMR_RATED, omega_base=SPEC.rated.omega,
                                  i_max=6.0, V_dc=SPEC.converter.V_dc, **over)
    return IRFOCController(ctrl_params, cfg)


def run(T_end, wref, load, ctrl=None, plant_params=P, iq_limit=None, meas=None, every=5, outputs=None):
    """Closed loop: measurements at t_k -> controller -> voltage held over [t_k, t_k+1)."""
    ctrl = ctrl or make()
    plant = ExactIM(plant_params)
    rec = []
    for k in range(int(round(T_end / DT))):
        t = k * DT
        ia, ib, ic = plant.phase_currents()
        wm = plant.w if meas is None else meas(k, plant.w)
        out = ctrl.compute_output(t, wref(t), ia, ib, ic, DT,
                                  i_q_limit=None if iq_limit is None else iq_limit(t), omega_meas=wm)
        ctrl.update(DT)
        if outputs is not None:
            outputs.append(out)
        if k % every == 0:
            rec.append((t, plant.w, out.omega_est, out.T_L_est, load(t), out.imr, out.imr_ref,
                        out.i_d_ref, out.i_q_ref, out.i_q_meas, out.i_q_sim, plant.torque(),
                        ctrl.speed_pi.integral, out.u_d, out.u_q, float(out.voltage_limited)))
        plant.step(DT, out.u_alpha, out.u_beta, load(t))
    a = np.array(rec)
    return {name: a[:, j] for j, name in enumerate(COLS)}, ctrl, plant


def ramp_to(w_final, t0=0.3, t_ramp=0.3, step_at=None, w_step=None):
    def f(t):
        if step_at is not None and t >= step_at:
            return w_step
        return 0.0 if t < t0 else min(1.0, (t - t0) / t_ramp) * w_final
    return f


def window(r, t0, t1):
    m = (r["t"] >= t0) & (r["t"] < t1)
    return {k: v[m] for k, v in r.items()}


# ------------------------------------------------------------------ pure functions

def test_transforms_roundtrip_and_amplitude_invariance():
    th = 0.7
    a, b, c = inverse_clarke(*inverse_park(2.0, 1.0, th))
    assert a + b + c == pytest.approx(0.0, abs=1e-12)
    d, q = park(*clarke(a, b, c), th)
    assert (d, q) == pytest.approx((2.0, 1.0))
    # a balanced set of amplitude I gives |i_alpha,beta| = I
    al, be = clarke(3.0, 3.0 * math.cos(-2 * math.pi / 3), 3.0 * math.cos(2 * math.pi / 3))
    assert math.hypot(al, be) == pytest.approx(3.0)


def test_limit_voltage_d_priority():
    assert limit_voltage(10.0, 20.0, 100.0) == (10.0, 20.0, False)
    ud, uq, lim = limit_voltage(60.0, 200.0, 100.0)
    assert lim and ud == 60.0 and uq == pytest.approx(80.0)
    ud, uq, lim = limit_voltage(-150.0, 5.0, 100.0)
    assert lim and ud == -100.0 and uq == 0.0


def test_limit_voltage_hexagon_is_the_inverters_range_with_d_priority():
    V = 556.0
    # the hexagon: radius 2/3 V_dc on a phase axis, V_dc/sqrt(3) between two of them
    for phi, r in ((0.0, 2 * V / 3), (math.pi / 6, V / math.sqrt(3)), (math.pi / 3, 2 * V / 3)):
        ud, uq, lim = limit_voltage_hexagon(0.0, 1000.0, phi - math.pi / 2, V)
        assert lim and ud == 0.0 and uq == pytest.approx(r, rel=1e-12)
    # inside: unchanged; on the boundary the largest line voltage is exactly V_dc
    rng = np.random.default_rng(1)
    for _ in range(200):
        ud, uq, th = rng.uniform(-400, 400), rng.uniform(-400, 400), rng.uniform(-4, 4)
        d, q, lim = limit_voltage_hexagon(ud, uq, th, V)
        span = max(abs(x) for x in line_voltages(*inverse_park(d, q, th)))
        if lim:
            assert span <= V * (1 + 1e-12)
            assert abs(q) <= abs(uq)
            if d == ud:                               # d kept: q cut to the boundary
                assert span == pytest.approx(V, rel=1e-9)
            else:                                     # d alone too large: cut to fit alone
                assert abs(d) < abs(ud)
        else:
            assert (d, q) == (ud, uq) and span <= V
    # d priority: a large q is cut first
    d, q, lim = limit_voltage_hexagon(-50.0, 900.0, 0.3, V)
    assert lim and d == -50.0 and 0 < q < 900.0


def test_flux_reference_field_weakening():
    wb = SPEC.rated.omega
    assert flux_reference(0.0, 2.2, wb) == 2.2
    assert flux_reference(-0.9 * wb, 2.2, wb) == 2.2
    assert flux_reference(2.0 * wb, 2.2, wb) == pytest.approx(1.1)
    assert flux_reference(-4.0 * wb, 2.2, wb) == pytest.approx(0.55)


# ------------------------------------------------------------------ simulated motor alone

def _open_loop_error(dt):
    """V/f start 2 -> 37 Hz in 0.4 s, no load; both models fed the same held voltage."""
    sim = SimulatedMotor(P, load_Kp=0.0, load_Ki=0.0)
    plant = ExactIM(P, n_sub=4 if dt > 1e-4 else 1)
    th_u, e_w, e_i = 0.0, 0.0, 0.0
    for k in range(int(round(0.8 / dt))):
        f = min(1.0, k * dt / 0.4) * 35.0 + 2.0
        ua, ub = inverse_park(10.0 + 6.0 * f, 0.0, th_u + math.pi * f * dt)
        th_u += 2 * math.pi * f * dt
        # the held alpha-beta voltage seen in the simulated frame at mid-period
        ud, uq = park(ua, ub, sim.state.theta_mr + 0.5 * sim.omega_mr() * dt)
        sim.compute_output(0.0)
        sim.update(dt, ud, uq)
        plant.step(dt, ua, ub, 0.0)
        isa, isb, _, _ = plant.currents()
        d, q = park(isa, isb, sim.state.theta_mr)
        e_w = max(e_w, abs(sim.state.omega_m - plant.w))
        e_i = max(e_i, math.hypot(d - sim.state.i_d, q - sim.state.i_q))
    return e_w, e_i, plant.w


def test_simulated_motor_matches_exact_machine_open_loop():
    """Eq. (1) as rebuilt == the stationary-frame T circuit (second-order convergence in dt)."""
    e_w, e_i, w_end = _open_loop_error(DT)
    e_w4, e_i4, _ = _open_loop_error(DT / 4)
    print(f"\nopen loop V/f start to {w_end / RPM:.0f} r/min: max |dw| {e_w:.2e} rad/s, |di| {e_i:.2e} A "
          f"at 200 us; {e_w4:.2e}, {e_i4:.2e} at 50 us")
    assert w_end > 100.0                 # it really accelerated (rad/s)
    assert e_w < 5e-3 and e_i < 1e-2     # rad/s, A
    assert e_w / e_w4 > 8.0 and e_i / e_i4 > 8.0   # the only error is the time step


def test_simulated_motor_static_friction():
    """(1e) with Fig. 1 friction: held below the breakaway torque, moves above it."""
    sim = SimulatedMotor(P, 0.0, 0.0)
    Kt = sim.Kt
    # magnetised, torque just below breakaway (0.15 N m): stays at exactly 0
    sim.reset(SimulatedMotorState(i_d=2.2, i_q=0.9 * P.T_breakaway / (Kt * 2.2), imr=2.2))
    uq = P.Rs * sim.state.i_q + 0.0
    for _ in range(200):
        sim.state.i_q = 0.9 * P.T_breakaway / (Kt * 2.2)
        sim.update(DT, P.Rs * 2.2, uq)
    assert sim.state.omega_m == 0.0 and sim.state.stuck
    # without static friction the same torque moves it
    sim2 = SimulatedMotor(P, 0.0, 0.0, static_friction=False)
    sim2.reset(SimulatedMotorState(i_d=2.2, i_q=0.9 * P.T_breakaway / (Kt * 2.2), imr=2.2))
    for _ in range(200):
        sim2.state.i_q = 0.9 * P.T_breakaway / (Kt * 2.2)
        sim2.update(DT, P.Rs * 2.2, uq)
    assert sim2.state.omega_m > 0.01
    # above breakaway it slides, and a load that reverses the net torque brings it back to rest
    sim.state.i_q = 2.0 * P.T_breakaway / (Kt * 2.2)
    sim.update(DT, P.Rs * 2.2, P.Rs * sim.state.i_q)
    assert sim.state.omega_m > 0.0 and not sim.state.stuck


def test_simulated_motor_parameter_update_and_errors():
    sim = SimulatedMotor(P, 1.0, 10.0)
    sim.set_parameters(Rs=9.0, Rr=6.0, Lr=0.46)
    assert sim.Tr == pytest.approx(0.46 / 6.0)
    assert sim.sigma == pytest.approx(1 - P.Lm ** 2 / (P.Ls * 0.46))
    with pytest.raises(ParameterError, match="Lr"):
        sim.set_parameters(Lr=0.4)          # < Lm
    with pytest.raises(ParameterError, match="Rr"):
        sim.set_parameters(Rr=float("nan"))
    with pytest.raises(InputError, match="i_q_meas"):
        sim.compute_output(float("nan"))
    sim.compute_output(0.0)
    with pytest.raises(InputError, match="u_q"):
        sim.update(DT, 0.0, float("inf"))


def test_controller_rejects_non_finite_inputs():
    c = make()
    for name, kwargs in [("omega_ref", dict(omega_ref=math.nan)), ("i_b", dict(i_b=math.inf)),
                         ("V_dc", dict(V_dc=math.nan)), ("i_q_limit", dict(i_q_limit=math.nan)),
                         ("omega_meas", dict(omega_meas=math.nan)), ("t", dict(t=math.inf))]:
        args = dict(t=0.0, omega_ref=0.0, i_a=0.0, i_b=0.0, i_c=0.0, dt=DT)
        args.update(kwargs)
        with pytest.raises(InputError, match=name):
            c.compute_output(**args)
    with pytest.raises(InputError, match="compute_output first"):
        c.update(DT)


# ------------------------------------------------------------------ closed loop

@pytest.fixture(scope="module")
def nominal():
    """0 -> 1000 r/min ramp (0.3-0.6 s), half rated load from 0.9 s, step to 1100 r/min at 2.5 s."""
    r, c, _ = run(3.5, ramp_to(W_REF, step_at=2.5, w_step=1100 * RPM), lambda t: T_HALF if t >= 0.9 else 0.0)
    return r


def test_sensorless_tracking_at_1000rpm_half_load(nominal):
    ss = window(nominal, 2.0, 2.5)
    est_err = np.max(np.abs(ss["w_est"] - ss["w"])) / RPM
    ref_err = np.max(np.abs(ss["w"] - W_REF)) / RPM
    print(f"\nsteady state 1000 r/min, {T_HALF} N m: |w_est - w| <= {est_err:.4f} r/min, "
          f"|w - w*| <= {ref_err:.4f} r/min")
    assert est_err < 0.5           # r/min
    assert ref_err < 0.5           # the reference is reached with the real shaft


def test_load_torque_estimate_converges(nominal):
    ss = window(nominal, 2.0, 2.5)
    tl_err = np.max(np.abs(ss["T_L_est"] - T_HALF))
    # the estimate is the shaft load only; friction is in the simulated motor's (1e)
    tr = window(nominal, 0.9, 2.5)
    settled = tr["t"][np.abs(tr["T_L_est"] - T_HALF) > 0.05 * T_HALF]
    t_settle = settled.max() - 0.9 if settled.size else 0.0
    dip = (W_REF - tr["w"].min()) / RPM
    print(f"\nT_L_est error {tl_err:.4f} N m, 5 % settling {t_settle:.3f} s, speed dip {dip:.1f} r/min")
    assert tl_err < 0.02
    assert t_settle < 0.4
    assert np.all(np.abs(ss["i_q_meas"] - ss["i_q_sim"]) < 0.01)


def test_speed_step_settles(nominal):
    st = window(nominal, 2.5, 3.5)
    w2 = 1100 * RPM
    outside = st["t"][np.abs(st["w"] - w2) > 0.02 * (w2 - W_REF)]
    t_settle = outside.max() - 2.5
    overshoot = (st["w"].max() - w2) / RPM
    print(f"\nspeed step 1000 -> 1100 r/min: 2 % settling {t_settle:.3f} s, overshoot {overshoot:.2f} r/min")
    assert t_settle < 0.5
    assert overshoot < 30.0
    assert abs(st["w_est"][-1] - st["w"][-1]) / RPM < 0.5


def test_measured_speed_is_not_used():
    """Corrupting the measured speed input changes nothing but its own log field."""
    load = lambda t: T_HALF if t >= 0.5 else 0.0
    rng = np.random.default_rng(0)
    garbage = rng.uniform(-500.0, 500.0, 10000)
    out_a, out_b = [], []
    run(0.8, ramp_to(W_REF, t0=0.2, t_ramp=0.2), load, outputs=out_a)
    run(0.8, ramp_to(W_REF, t0=0.2, t_ramp=0.2), load, outputs=out_b,
        meas=lambda k, w: float(garbage[k]))
    assert len(out_a) == len(out_b)
    assert any(a.omega_meas != b.omega_meas for a, b in zip(out_a, out_b))
    for a, b in zip(out_a, out_b):
        da, db = a.__class__.__slots__, b.__class__.__slots__
        assert [getattr(a, f) for f in da if f != "omega_meas"] == \
               [getattr(b, f) for f in db if f != "omega_meas"]


def test_field_weakening_reduces_flux_above_base_speed():
    w2 = 2000 * RPM
    r, _, _ = run(2.0, ramp_to(w2, t_ramp=0.6), lambda t: 0.0)
    ss = window(r, 1.7, 2.0)
    expected = IMR_RATED * SPEC.rated.omega / w2
    below = window(r, 0.3, 0.45)
    print(f"\n2000 r/min: |imr|* = {ss['imr_ref'].mean():.4f} A (expected {expected:.4f}), "
          f"|imr| = {ss['imr'].mean():.4f} A, |u| = {np.hypot(ss['u_d'], ss['u_q']).max():.1f} V "
          f"<= {SPEC.converter.V_dc / math.sqrt(3):.1f} V")
    assert np.all(below["imr_ref"] == IMR_RATED)
    assert ss["imr_ref"].mean() == pytest.approx(expected, rel=1e-3)
    assert ss["imr"].mean() == pytest.approx(expected, rel=0.01)
    assert abs(ss["w"].mean() - w2) / RPM < 1.0
    # steady field weakening stays in the linear range; transients may use the hexagon
    assert np.all(np.hypot(ss["u_d"], ss["u_q"]) <= SPEC.converter.V_dc / math.sqrt(3) + 1e-9)
    assert np.all(np.hypot(r["u_d"], r["u_q"]) <= 2.0 / 3.0 * SPEC.converter.V_dc + 1e-9)


def test_rated_point_needs_overmodulation_on_the_rectifier_link():
    """Hot machine (Rs 9.68, Rr 5.99 ohm) at 1420 r/min and rated 6.7 N m: |u| exceeds the
    linear range V_dc/sqrt(3) = 321 V of the 556 V link; the hexagon holds the speed, the
    circle alone cannot (the drive is voltage-limited and sags)."""
    hot = P.replace(Rs=9.68, Rr=5.99)
    W = SPEC.rated.omega
    err = {}
    for om in (True, False):
        r, _, _ = run(1.3, ramp_to(W, t0=0.1, t_ramp=0.4), lambda t: SPEC.rated.T if t >= 0.55 else 0.0,
                      ctrl=make(hot, overmodulation=om), plant_params=hot)
        ss = window(r, 1.0, 1.3)
        err[om] = (ss["w"].mean() - W) / RPM
        u = np.hypot(ss["u_d"], ss["u_q"])
        if om:
            assert u.max() > SPEC.converter.V_dc / math.sqrt(3) + 5.0
        else:
            assert u.max() <= SPEC.converter.V_dc / math.sqrt(3) + 1e-9
    print(f"\nrated point, hot: speed error {err[True]:.3f} r/min with overmodulation, "
          f"{err[False]:.1f} r/min in the linear range only")
    assert abs(err[True]) < 0.5
    assert err[False] < -10.0


def test_anti_windup_under_iq_limit():
    """Speed step with i_q limited to 1 A by the protection: back-calculation vs plain PI."""
    res = {}
    for aw in (True, False):
        r, _, _ = run(1.5, lambda t: 0.0 if t < 0.3 else W_REF, lambda t: 0.0,
                      ctrl=make(anti_windup=aw), iq_limit=lambda t: 1.0)
        res[aw] = r
        assert np.max(r["i_q_ref"]) <= 1.0 + 1e-12
    ov_aw = (res[True]["w"].max() - W_REF) / RPM
    ov_plain = (res[False]["w"].max() - W_REF) / RPM
    int_aw = np.max(np.abs(res[True]["speed_int"]))
    print(f"\ni_q limited to 1 A: overshoot {ov_aw:.1f} r/min with anti-windup, {ov_plain:.1f} r/min "
          f"without; max speed integrator {int_aw:.3f} A")
    assert int_aw <= 1.0 + 1e-9            # integrator never beyond the limit
    assert ov_aw < 80.0
    assert ov_plain > 5 * ov_aw


def test_detuned_rotor_resistance_gives_speed_error_and_update_removes_it():
    """Hot rotor (plant Rr +30 %) with the cold nominal model: the speed falls below the
    target (the paper's Fig. 10 drift); giving the simulated motor the right Rr removes it."""
    hot = P.replace(Rr=1.3 * P.Rr)
    load = lambda t: T_HALF if t >= 0.9 else 0.0
    r_cold, c, _ = run(2.5, ramp_to(W_REF), load, plant_params=hot)
    err_cold = (window(r_cold, 2.0, 2.5)["w"].mean() - W_REF) / RPM
    est_cold = (window(r_cold, 2.0, 2.5)["w_est"].mean() - W_REF) / RPM
    ctrl = make()
    ctrl.set_parameters(Rr=hot.Rr)
    r_upd, _, _ = run(2.5, ramp_to(W_REF), load, ctrl=ctrl, plant_params=hot)
    err_upd = (window(r_upd, 2.0, 2.5)["w"].mean() - W_REF) / RPM
    # the slip the nominal model misses: s_true * (1 - Rr_model/Rr_true)
    print(f"\nplant Rr x1.3: speed error {err_cold:.2f} r/min with cold Rr (estimate {est_cold:+.3f}), "
          f"{err_upd:.3f} r/min with Rr updated")
    assert abs(est_cold) < 0.5            # the estimate is on target, the shaft is not
    assert err_cold < -3.0
    assert abs(err_upd) < 0.5
