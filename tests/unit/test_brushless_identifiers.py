"""STR (seed 001 eq. (9.4)) and MRAS (eqs. (9.5)-(9.9)) identifiers of L and K_e on the rig's
PMSM core (drive_plant.pmsm.PMSMMotor with the Grcar flux harmonics) under the rig's FOC in
torque control, at constant speed (large inertia), with current-sensor noise."""

import math

import numpy as np
import pytest

from drive_control.pmsm_foc import PMSMFOCConfig, PMSMFOCController
from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_core.pmsm_params import grcar_pmac_extras
from drive_core.transforms import clarke, park
from drive_estimators.brushless_identifiers import MRASIdentifier, STRIdentifier, period_regression
from drive_plant.pmsm import PMSMMotor

P = load_machine("grcar_pmac").parameters
DT = 1e-4
KT = 1.5 * P.p * P.psi_pm


def _drive(omega_m, i_q, T, idents, T_r=20.0, T_s=20.0, noise=0.01, seed=0, dR=0.0):
    """Run the core at ``omega_m`` with ``i_q`` commanded; feed every identifier each period.

    ``dR``: the identifiers' resistance error [ohm]. Returns the motor and the estimates
    ``[period, identifier, (L, Ke)]``."""
    m = PMSMMotor(P.replace(J=1e3), grcar_pmac_extras(), omega_m=omega_m, i_q=i_q, T_s=T_s, T_r=T_r)
    foc = PMSMFOCController(P, PMSMFOCConfig.for_machine(P, V_dc=300.0, i_max=40.0))
    rng = np.random.default_rng(seed)
    for idn in idents:
        idn.set_resistance(m.resistance() + dR)      # the seed: "armature resistance is measured"

    def sample():
        return [x + noise * rng.standard_normal() for x in m.phase_currents()]

    cur = sample()
    out = []
    for _ in range(int(round(T / DT))):
        th0 = m.theta_e
        i0 = park(*clarke(*cur), th0)
        c = foc.compute_output(0.0, *cur, m.theta_m, m.omega_m, DT, torque_ref=KT * i_q)
        foc.update(DT)
        va, vb = clarke(c.v_a, c.v_b, c.v_c)
        m.step(DT, va, vb, 0.0, frame="ab")
        cur = sample()
        i1 = park(*clarke(*cur), m.theta_e)
        u = park(va, vb, 0.5 * (th0 + m.theta_e))     # the held stationary voltage, mid-period
        out.append([idn.step(i0, i1, u, P.p * m.omega_m) for idn in idents])
    return m, np.array(out)


def _pair(L0=1.3 * P.Lq, Ke0=0.8 * P.psi_pm):
    return [STRIdentifier(P, DT, L0=L0, Ke0=Ke0),
            MRASIdentifier.design(P, DT, P.p * 100.0, 8.0, tau=0.05, L0=L0, Ke0=Ke0)]


def _errors(m, est, window=0.05):
    n = int(window / DT)
    mean = est[-n:].mean(axis=0)
    Ke = m.remanence_ratio() * P.psi_pm          # the plant's fundamental EMF flux Psi_q0
    return mean[:, 0] / P.Lq - 1.0, mean[:, 1] / Ke - 1.0


def test_regression_is_exact_for_the_steady_state_equations():
    # v_d = -w L i_q, v_q = R i_q + w Ke at constant currents: y = a theta exactly
    w, i_q = 400.0, 5.0
    r = period_regression(DT, (0.0, i_q), (0.0, i_q), (-w * P.Lq * i_q, P.R * i_q + w * P.psi_pm), w, P.R)
    assert r.y_d == pytest.approx(r.a_d / P.Lq, rel=1e-12)
    assert r.y_q == pytest.approx((r.a_q - r.w * P.psi_pm) / P.Lq, abs=1e-12)


def test_both_converge_to_the_plant_at_rated_load():
    """From L 30 % high and K_e 20 % low, 200 rad/s, i_q = 13 A (the seed's Fig. 9-3 load)."""
    m, est = _drive(200.0, 13.0, 0.15, _pair())
    eL, eK = _errors(m, est)
    assert np.all(np.abs(eL) < 0.01), eL
    assert np.all(np.abs(eK) < 0.01), eK
    assert est[0, 0, 0] > 1.05 * P.Lq or est[0, 1, 0] > 1.05 * P.Lq     # they started away


def test_light_load_and_low_speed_slow_the_mras_but_not_the_str():
    """2.6 A at 50 rad/s: the regressor of L falls with load x speed. The STR's least squares
    normalises it away; the MRAS's fixed sign-law gains (designed at 400 rad/s, 8 A) converge
    ~6x slower - the seed's larger errors at light load and low speed (Figs. 9-3, 9-5)."""
    m, est = _drive(50.0, 2.6, 0.3, _pair())
    eL, eK = _errors(m, est)
    assert abs(eL[0]) < 0.02 and abs(eK[0]) < 0.005
    assert 0.03 < eL[1] < 0.2          # still converging from +30 %
    assert abs(eK[1]) < 0.03


def test_both_follow_the_heated_magnet():
    """Magnets at 100 degC (remanence -8 %), winding at 80 degC (its R given to the model)."""
    m, est = _drive(150.0, 13.0, 0.15, _pair(L0=P.Lq, Ke0=P.psi_pm), T_r=100.0, T_s=80.0)
    assert m.remanence_ratio() == pytest.approx(0.92, abs=1e-3)
    eL, eK = _errors(m, est)
    assert np.all(np.abs(eK) < 0.01), eK          # relative to the heated 0.92 psi_pm
    assert np.all(np.abs(eL) < 0.01), eL
    assert est[-1, 0, 1] < 0.93 * P.psi_pm


def test_resistance_error_biases_ke_by_delta_r_iq_over_omega():
    """The seed's reason for the K_e error at low speed: Delta K_e = Delta R i_q / omega_e."""
    dR = 0.05
    _, est = _drive(30.0, 13.0, 0.2, [STRIdentifier(P, DT)], noise=0.0)
    _, est_dR = _drive(30.0, 13.0, 0.2, [STRIdentifier(P, DT)], noise=0.0, dR=dR)
    shift = est_dR[-200:, 0, 1].mean() - est[-200:, 0, 1].mean()
    assert shift == pytest.approx(-dR * 13.0 / (P.p * 30.0), rel=0.05)


def test_current_noise_in_closed_loop_biases_light_load_L():
    """At 26 rad/s and 2.7 A (experiment 5's lightest point) the d-axis regressor is 0.57 V x T;
    the FOC's voltage answers the noise of the sample each increment starts from, which
    biases the least-squares 1/L by ~ T K_p sigma^2 L / a_d^2: L -3 % with the rig's noise."""
    out = []
    for n in (0.0, 0.0115):
        m, est = _drive(26.18, 2.73, 0.2, [STRIdentifier(P, DT)], noise=n)
        out.append(_errors(m, est, 0.08)[0][0])
    assert abs(out[0]) < 0.003
    assert -0.045 < out[1] < -0.015


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match="memory"):
        STRIdentifier(P, DT, memory=DT / 2)
    with pytest.raises(ParameterError, match="K_I"):
        MRASIdentifier(P, DT, K_I=(-1.0, 1.0))
    with pytest.raises(ParameterError, match="omega_e"):
        MRASIdentifier.design(P, DT, 0.0, 5.0)
    with pytest.raises(ParameterError, match="PMSMParams"):
        STRIdentifier(load_machine("festo_emms_as_70").parameters, DT)
    with pytest.raises(InputError, match="u_d"):
        STRIdentifier(P, DT).step((0.0, 1.0), (0.0, 1.0), (math.nan, 1.0), 100.0)


def test_identifier_stage_refuses_bad_parameters_and_skips_lost_samples():
    from drive_estimators.brushless_identifier_stage import BrushlessIdentifierStage

    with pytest.raises(ParameterError, match="voltage"):
        BrushlessIdentifierStage({"voltage": "measured"})
    with pytest.raises(ParameterError, match="pmsm machine"):
        BrushlessIdentifierStage({"machine": "festo_emms_as_70"})
    with pytest.raises(ParameterError, match="L0_factor"):
        BrushlessIdentifierStage({"L0_factor": 0.0})
    st = BrushlessIdentifierStage({"L0_factor": 1.3})
    assert [i.key for i in st.inputs_used()] == ["phase_currents", "phase_voltages", "shaft"]
    cur = {"x": 1.0, "y": -0.5, "z": -0.5}
    volt = {"x": 0.0, "y": 0.0, "z": 0.0}
    out = st.step(0, 0, {"phase_currents": cur, "phase_voltages": volt,
                         "shaft": {"position": 0.0, "velocity": 10.0}})
    assert out["ident_str"]["x"] == pytest.approx(1.3 * P.Lq)
    assert st.step(1, 100_000, {"phase_currents": cur, "phase_voltages": volt}) == {}
    assert "lost" in st.faults[-1]
    commanded = BrushlessIdentifierStage({"voltage": "commanded"})
    assert ("voltage_command", 1) in [(i.key, i.lag) for i in commanded.inputs_used()]
