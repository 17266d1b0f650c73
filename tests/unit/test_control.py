"""Controllers: PI/PID anti-windup, DC cascade and the seed 002 PID loop on exact linear plants.

The plants here are small exact (zero-order-hold) discretisations of the linear DC machine,
written in this file so the controller tests do not depend on drive_plant.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.linalg import expm

from drive_control.dc_cascade import (CascadeGains, ControlInputs, ControlOutput, DCCascadeController,
                                      DCPIDSpeedController, OpenLoopController, PIDGains,
                                      make_controller, pid_closed_loop_tf, seed_pid_gains)
from drive_control.pi import PI, PID
from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine

DT = 1e-4


class LinearDCPlant:
    """Exact ZOH discretisation of ``L di/dt = v - R i - Ke w``, ``J dw/dt = Kt i - B w - T_L``,
    ``dtheta/dt = w``; optional encoder-like speed: angle difference over ``window`` periods.
    """

    def __init__(self, p, dt=DT, window=0):
        A = np.array([[-p.R / p.L, -p.Ke / p.L, 0.0], [p.Kt / p.J, -p.B / p.J, 0.0], [0.0, 1.0, 0.0]])
        Bm = np.array([[1.0 / p.L, 0.0], [0.0, -1.0 / p.J], [0.0, 0.0]])
        M = np.zeros((5, 5))
        M[:3, :3], M[:3, 3:] = A, Bm
        E = expm(M * dt)
        self.Phi, self.Gam = E[:3, :3], E[:3, 3:]
        self.x = np.zeros(3)
        self.dt = dt
        self.window = window
        self._theta = [0.0] * (window + 1)  # at rest before t = 0

    def step(self, v, T_L=0.0):
        self.x = self.Phi @ self.x + self.Gam @ np.array([v, T_L])
        if self.window:
            self._theta.append(float(self.x[2]))
            del self._theta[0]

    @property
    def i(self):
        return float(self.x[0])

    @property
    def w(self):
        return float(self.x[1])

    @property
    def w_meas(self):
        """Measured speed: exact, or the windowed angle difference (no quantisation)."""
        if not self.window:
            return float(self.x[1])
        return (self._theta[-1] - self._theta[0]) / (self.window * self.dt)


@pytest.fixture(scope="module")
def spec():
    return load_machine("festo_emms_as_70")


@pytest.fixture(scope="module")
def seed_spec():
    return load_machine("festo_emms_as_70_seed")


# ---------------------------------------------------------------------------- PI / PID


def test_pi_is_two_phase_and_saturates():
    pi = PI(2.0, 10.0, u_min=-1.0, u_max=1.0)
    assert pi.compute_output(0.25) == pytest.approx(0.5)
    assert pi.compute_output(0.25) == pytest.approx(0.5)  # compute does not integrate
    pi.update(0.1, 0.25, 0.5)
    assert pi.integral == pytest.approx(0.25)  # Ki dt e
    assert pi.compute_output(0.25) == pytest.approx(0.75)
    assert pi.compute_output(5.0) == 1.0
    assert pi.last_unsaturated == pytest.approx(10.25)
    assert pi.compute_output(5.0, u_min=-3.0, u_max=3.0) == 3.0  # limits per call
    with pytest.raises(InputError, match="u_min"):
        pi.compute_output(0.0, u_min=2.0, u_max=1.0)
    with pytest.raises(ParameterError, match="PI.Kp"):
        PI(-1.0, 1.0)
    with pytest.raises(InputError, match="non-finite error"):
        pi.compute_output(math.nan)


def test_pi_integrator_does_not_wind_up_under_saturation():
    aw = PI(1.0, 100.0, u_min=-2.0, u_max=2.0)
    plain = PI(1.0, 100.0, u_min=-2.0, u_max=2.0, anti_windup=False)
    for _ in range(10000):  # 1 s of a constant error of 5 with the output pinned at 2
        for c in (aw, plain):
            u = c.compute_output(5.0)
            c.update(DT, 5.0, u)
    # back-calculation with T_t = Kp/Ki: the integrator settles at the applied output
    # (Ki e + (u_applied - Kp e - I)/T_t = 0  <=>  I = u_applied)
    assert aw.integral == pytest.approx(2.0, abs=1e-6)
    assert plain.integral == pytest.approx(100.0 * 5.0 * 1.0, rel=1e-6)  # Ki * e * t
    # realized value different from the saturated one (e.g. a later limiter): tracks that
    for _ in range(2000):
        aw.compute_output(5.0)
        aw.update(DT, 5.0, 0.5)
    assert aw.integral == pytest.approx(0.5, abs=1e-6)


def _first_order_loop(controller, t_end=3.0, dt=1e-3, tau=0.1, ref=1.0):
    """PI on y' = (u - y)/tau with |u| <= 1.2 (a reference needing 1.0 of 1.2 available)."""
    a = math.exp(-dt / tau)
    y, ys = 0.0, []
    for _ in range(int(t_end / dt)):
        e = ref - y
        u = controller.compute_output(e, -1.2, 1.2)
        controller.update(dt, e, u)
        y = a * y + (1 - a) * u
        ys.append(y)
    return np.array(ys)


def test_anti_windup_recovers_faster_than_plain_pi():
    # an aggressive integral so that the output saturates for a long time on the step
    kw = dict(Kp=0.5, Ki=50.0)
    y_aw = _first_order_loop(PI(**kw))
    y_plain = _first_order_loop(PI(**kw, anti_windup=False))
    dt = 1e-3

    def settle(y):
        out = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
        return (out[-1] + 1) * dt

    os_aw, os_plain = y_aw.max() - 1.0, y_plain.max() - 1.0
    assert os_plain > 0.15               # the wound-up integrator overshoots badly (19 %)
    assert os_aw < 0.4 * os_plain        # 5.9 %
    assert settle(y_aw) < 0.5 * settle(y_plain)  # 0.31 s against 0.82 s
    assert abs(y_aw[-1] - 1.0) < 1e-3


def test_pid_filtered_derivative():
    Kd, Tf = 0.5, 0.01
    pid = PID(0.0, 0.0, Kd, Tf)
    slope = 3.0
    out = []
    for k in range(2000):  # ramp e = slope * t: derivative -> Kd * slope after a few Tf
        e = slope * k * DT
        u = pid.compute_output(e)
        pid.update(DT, e, u)
        out.append(u)
    assert out[0] == 0.0  # no kick on the first sample (filter starts at the first value)
    # exact first-order filter response to a ramp: Kd*slope*(1 - exp(-t/Tf)), here t = 0.2 s
    # (the exact filter of the held signal lags a sampled ramp by Tf + ~dt/2)
    alpha = -math.expm1(-DT / Tf)
    assert out[-1] == pytest.approx(Kd * slope * DT / (Tf * alpha), rel=1e-6)
    assert out[-1] == pytest.approx(Kd * slope, rel=0.01)
    k10 = int(round(Tf / DT)) + 1
    assert out[k10] == pytest.approx(Kd * slope * (1 - math.exp(-1.0)), rel=0.02)
    with pytest.raises(ParameterError, match="T_f"):
        PID(1.0, 1.0, 0.1, 0.0)


# ---------------------------------------------------------------------------- cascade


def _run_cascade(spec, ctrl, plant, omega_ref_fn, T_L_fn, t_end, i_max, V_dc):
    n = int(round(t_end / DT))
    rec = np.zeros((n, 5))  # t, w, i, v_ref, i_ref
    for k in range(n):
        t = k * DT
        out = ctrl.step(ControlInputs(omega_ref_fn(t), plant.w, plant.i, i_max, V_dc))
        rec[k] = (t, plant.w, plant.i, out.v_ref, out.i_ref)
        plant.step(out.v_ref, T_L_fn(t))
    return rec


def test_cascade_gains_design(spec):
    p = spec.parameters
    g = CascadeGains.design(p)
    assert g.omega_c == pytest.approx(2 * math.pi * 300)
    assert g.omega_s == pytest.approx(g.omega_c / 10)
    assert g.Kp_i == pytest.approx(p.L * g.omega_c)
    assert g.Ki_i == pytest.approx(p.R * g.omega_c)
    # speed loop: double pole at -omega_s of J s^2 + (B + Kt Kp) s + Kt Ki
    roots = np.roots([p.J, p.B + p.Kt * g.Kp_w, p.Kt * g.Ki_w])
    assert np.allclose(roots, -g.omega_s, rtol=1e-4)
    with pytest.raises(ParameterError, match="omega_s"):
        CascadeGains.design(p, omega_s=0.6 * g.omega_c)


def test_cascade_small_step_is_first_order_at_omega_s(spec):
    # reference weight b_w cancels the PI zero: w/w_ref = omega_s/(s + omega_s) (no overshoot)
    p = spec.parameters
    g = CascadeGains.design(p)
    assert g.b_w == pytest.approx(g.Ki_w / (g.Kp_w * g.omega_s))
    ctrl = DCCascadeController(p, g, DT)
    plant = LinearDCPlant(p)
    rec = _run_cascade(spec, ctrl, plant, lambda t: 20.0, lambda t: 0.0, 0.1, 10.0, 400.0)
    t, w = rec[:, 0], rec[:, 1]
    assert np.max(w) < 20.0 * 1.005
    t63 = t[np.argmax(w >= 20.0 * (1 - math.exp(-1)))]
    assert t63 == pytest.approx(1.0 / g.omega_s, rel=0.15)  # current loop + sampling lag
    # the plain PI (b_w = 1) overshoots: its zero at Ki/Kp = omega_s J omega_s/(2 J omega_s - B)
    # (0.61 omega_s here, omega_s/2 if B = 0, where the overshoot is e^-2 = 13.5 %)
    plain = DCCascadeController(p, dataclasses.replace(g, b_w=1.0), DT)
    rec = _run_cascade(spec, plain, LinearDCPlant(p), lambda t: 20.0, lambda t: 0.0, 0.1, 10.0, 400.0)
    assert np.max(rec[:, 1]) / 20.0 - 1.0 > 0.05


def test_cascade_reaches_reference_and_rejects_load_step(spec):
    p = spec.parameters
    i_max, V_dc = spec.rated.I, spec.converter.V_dc  # the protection's limit when tripped
    ctrl = DCCascadeController(p, CascadeGains.design(p), DT)
    plant = LinearDCPlant(p)
    T_load = 0.5
    rec = _run_cascade(spec, ctrl, plant, lambda t: 200.0, lambda t: T_load if t >= 0.25 else 0.0,
                       0.5, i_max, V_dc)
    t, w, i, v, i_ref = rec.T
    before = (t > 0.2) & (t < 0.25)
    assert np.all(np.abs(w[before] - 200.0) < 0.5)                 # reached within 0.25 %
    i_ss = p.B * 200.0 / p.Kt
    assert np.mean(i[before]) == pytest.approx(i_ss, rel=0.02)
    # the current limit shapes the start: i_ref saturates at i_max and the current follows
    assert np.max(np.abs(i_ref)) <= i_max + 1e-12
    assert np.max(i_ref) == pytest.approx(i_max)
    assert np.max(np.abs(i)) < 1.05 * i_max
    assert np.max(np.abs(v)) <= V_dc + 1e-9
    # load step of 0.5 N m at 0.25 s. Linear theory (current loop ideal, double pole at
    # -omega_s): w/T_L = -s/(J (s + omega_s)^2), so the dip is T/(J omega_s e) at 1/omega_s
    after = t >= 0.25
    g = ctrl.gains
    dip_theory = T_load / (p.J * g.omega_s * math.e)
    assert 200.0 - np.min(w[after]) == pytest.approx(dip_theory, rel=0.15)
    t_dip = t[after][np.argmin(w[after])] - 0.25
    assert t_dip == pytest.approx(1.0 / g.omega_s, rel=0.25)
    late = t > 0.35
    assert np.all(np.abs(w[late] - 200.0) < 0.5)
    assert np.mean(i[t > 0.45]) == pytest.approx((p.B * 200.0 + T_load) / p.Kt, rel=0.01)


def test_cascade_respects_v_dc_without_wind_up(spec):
    p = spec.parameters
    V_dc = 150.0  # top speed about V_dc / Ke = 188 rad/s: the 300 rad/s reference is unreachable
    ctrl = DCCascadeController(p, CascadeGains.design(p), DT)
    plant = LinearDCPlant(p)
    rec = _run_cascade(spec, ctrl, plant, lambda t: 300.0 if t < 0.3 else 100.0, lambda t: 0.0,
                       0.5, 2 * spec.rated.I, V_dc)
    t, w, i, v, i_ref = rec.T
    assert np.max(np.abs(v)) <= V_dc + 1e-9
    assert ctrl.voltage_saturated is False  # at the end, tracking again
    # saturated for a long time; after the reference drops it reaches 100 rad/s quickly and
    # without the large undershoot a wound-up speed integrator would give
    after = t >= 0.3
    k_reach = np.argmax(w[after] <= 101.0)
    assert t[after][k_reach] - 0.3 < 0.06
    assert np.min(w[after]) > 90.0
    assert np.all(np.abs(w[t > 0.45] - 100.0) < 0.5)


def test_cascade_zero_current_limit_gives_no_torque(spec):
    p = spec.parameters
    ctrl = DCCascadeController(p, CascadeGains.design(p), DT)
    plant = LinearDCPlant(p)
    rec = _run_cascade(spec, ctrl, plant, lambda t: 200.0, lambda t: 0.0, 0.05, 0.0, 400.0)
    assert np.all(rec[:, 4] == 0.0)
    assert np.max(np.abs(rec[:, 2])) < 1e-9


def test_cascade_input_errors_name_the_quantity(spec):
    ctrl = make_controller("cascade", spec, DT)
    with pytest.raises(InputError, match="omega_m"):
        ctrl.step(ControlInputs(100.0, math.nan, 0.0, 5.0, 400.0))
    with pytest.raises(InputError, match="i_max"):
        ctrl.step(ControlInputs(100.0, 0.0, 0.0, -1.0, 400.0))
    with pytest.raises(InputError, match="V_dc"):
        ctrl.step_values(100.0, 0.0, 0.0, 1.0, 0.0)


# ---------------------------------------------------------------------------- seed PID


def _seed_pid_step(seed_spec, gains, amplitude=429.35, t_end=0.3, V_dc=400.0, window=10):
    p = seed_spec.parameters
    ctrl = DCPIDSpeedController(p, gains, DT)
    plant = LinearDCPlant(p, window=window)
    n = int(round(t_end / DT)) + 1
    t = np.arange(n) * DT
    w = np.zeros(n)
    v = np.zeros(n)
    for k in range(n):
        w[k] = plant.w
        out = ctrl.step(ControlInputs(amplitude, plant.w_meas, plant.i, 1e9, V_dc))
        v[k] = out.v_ref
        assert math.isnan(out.i_ref)
        plant.step(out.v_ref)
    return t, w, v


def _metrics(t, w, final=429.35):
    from drive_rig.metrics import step_metrics

    return step_metrics(t, w, t_step=0.0, initial=0.0, final=final, reference=final)


def _check(m, figures, rel=0.01, abs_os=0.05):
    assert m.rise_time == pytest.approx(figures["rise_time"], rel=rel)
    assert m.settling_time == pytest.approx(figures["settling_time"], rel=rel)
    assert m.overshoot_percent == pytest.approx(figures["overshoot"], abs=abs_os)


def test_seed_pid_design_is_what_it_claims(seed_spec):
    from drive_rig.metrics import transfer_function_metrics

    design = seed_pid_gains()
    assert "eq. (3)" in design.rationale
    assert design.dt == DT and design.speed_window == seed_spec.sensors.speed_window
    num, den = pid_closed_loop_tf(seed_spec.parameters, design.gains)
    _check(transfer_function_metrics(num, den, 0.3, n=6001), design.predicted_continuous)

    # the discrete controller at 10 kHz on the exact ZOH plant, exact speed
    t, w, v = _seed_pid_step(seed_spec, design.gains, window=0)
    _check(_metrics(t, w), design.predicted_ideal_sensor)
    # ... and with the rig's encoder speed (1 ms window = 10 periods): the design case
    t, w, v = _seed_pid_step(seed_spec, design.gains, window=10)
    m = _metrics(t, w)
    pred = design.predicted
    _check(m, pred)
    assert abs(w[-1] - 429.35) < 0.05                      # integral action: no offset
    assert np.max(v) == pytest.approx(pred["peak_voltage"], rel=0.01)
    assert np.max(v) < 400.0                               # linear: never saturated
    # and near the seed's claims (rise ~25 ms, settling ~50 ms, overshoot ~5 %)
    claimed = design.claimed
    assert abs(m.rise_time - claimed["rise_time"]) < 0.25 * claimed["rise_time"]
    assert abs(m.settling_time - claimed["settling_time"]) < 0.2 * claimed["settling_time"]
    assert abs(m.overshoot_percent - claimed["overshoot"]) < 1.0


def test_seed_pid_is_robust_to_the_speed_window(seed_spec):
    # the design keeps a modulus margin of 0.5 with the 1 ms window: a 2 ms window still
    # works, where the unconstrained optimum (fast pair ~2700 rad/s) oscillates already at 1 ms
    t, w, v = _seed_pid_step(seed_spec, seed_pid_gains().gains, window=20)
    assert _metrics(t, w).overshoot_percent < 15.0
    assert np.all(np.abs(w[t > 0.15] - 429.35) < 1.0)
    fragile = PIDGains(Kp=0.090, Ki=46.4, Kd=3.39e-3, T_f=5e-4)
    t, w, v = _seed_pid_step(seed_spec, fragile, window=0)
    assert _metrics(t, w).overshoot_percent < 6.0            # fine with an exact speed ...
    t, w, v = _seed_pid_step(seed_spec, fragile, window=10)
    assert np.max(np.abs(w[t > 0.15] - 429.35)) > 20.0       # ... not with the encoder


def test_seed_pid_anti_windup_at_v_dc(seed_spec):
    # with a 100 V link the 429 rad/s reference is out of reach (top speed ~185 rad/s) and
    # the output sits at V_dc for 0.2 s; back-calculation keeps the integrator at the
    # applied voltage, a plain integrator winds up to Ki * 0.2 s * ~240 rad/s ~ 2300 V
    gains = seed_pid_gains().gains
    integrals = {}
    for aw in (True, False):
        ctrl = DCPIDSpeedController(seed_spec.parameters, gains, DT)
        ctrl.pid = PID(gains.Kp, gains.Ki, gains.Kd, gains.T_f, anti_windup=aw)
        plant = LinearDCPlant(seed_spec.parameters)
        for _ in range(2000):
            out = ctrl.step(ControlInputs(429.35, plant.w, plant.i, 0.0, 100.0))
            assert abs(out.v_ref) <= 100.0
            plant.step(out.v_ref)
        integrals[aw] = ctrl.pid.integral
    assert integrals[True] == pytest.approx(100.0, abs=5.0)
    assert integrals[False] > 1500.0


# ---------------------------------------------------------------------------- selection


def test_make_controller_by_name(spec):
    c = make_controller("cascade", spec, DT, omega_c=2 * math.pi * 200, Kp_w=0.05)
    assert isinstance(c, DCCascadeController)
    assert c.gains.omega_c == pytest.approx(2 * math.pi * 200)
    assert c.gains.Kp_i == pytest.approx(spec.parameters.L * 2 * math.pi * 200)
    assert c.gains.Kp_w == 0.05
    assert c.describe()["kind"] == "cascade"
    pid = make_controller("pid", spec, DT, Kp=0.2)
    assert isinstance(pid, DCPIDSpeedController) and pid.gains.Kp == 0.2
    assert pid.gains.Ki == seed_pid_gains().gains.Ki
    ol = make_controller("open_loop", spec, DT)
    assert isinstance(ol, OpenLoopController)
    with pytest.raises(ParameterError, match="'vector'"):
        make_controller("vector", spec, DT)
    with pytest.raises(ParameterError, match="Kq"):
        make_controller("cascade", spec, DT, Kq=1.0)
    with pytest.raises(ParameterError, match="omega_c"):
        make_controller("pid", spec, DT, omega_c=1.0)
    with pytest.raises(ParameterError, match="derivative_on"):
        make_controller("pid", spec, DT, derivative_on="sideways")
    with pytest.raises(ParameterError, match="Kp"):
        make_controller("open_loop", spec, DT, Kp=1.0)


def test_common_interface(spec):
    inp = ControlInputs(omega_ref=100.0, omega_m=0.0, i_a=0.0, i_max=5.0, V_dc=400.0, v_cmd=500.0)
    for kind in ("cascade", "pid", "open_loop"):
        c = make_controller(kind, spec, DT)
        out = c.step(inp)
        assert isinstance(out, ControlOutput)
        assert abs(out.v_ref) <= 400.0
        c.reset()
    ol = make_controller("open_loop", spec, DT)
    assert ol.step(500.0).v_ref == spec.converter.V_dc
    out = ol.step(-120.0)
    assert out.v_ref == -120.0 and math.isnan(out.i_ref)  # no current loop: NaN reference
    assert ol.step(inp).v_ref == 400.0
    with pytest.raises(InputError, match="v_cmd"):
        ol.step(math.nan)


def test_pid_gains_validation():
    with pytest.raises(ParameterError, match="Ki"):
        PIDGains(Kp=1.0, Ki=-1.0, Kd=0.0, T_f=0.0)
    g = dataclasses.replace(seed_pid_gains().gains, derivative_on="error")
    assert g.derivative_on == "error"
