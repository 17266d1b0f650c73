"""Inertia identification (seed 001 eqs. (9.48)-(9.53)) and the self-tuning speed controller
(Fig. 9-23) on the rig's DC motor core, with the inertia switched between J_n and 3 J_n
(Fig. 9-24: T2 = 100 us, T1 = 5 ms, M = 50)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_estimators.inertia_identifier import InertiaIdentifier
from drive_rig.motion_analysis import inertia_switch_run

T2, K, M = 1e-4, 50, 50
T1 = K * T2
SPEC = load_machine("festo_emms_as_70")
P = SPEC.parameters


def test_exact_data_give_the_inertia_and_the_window_forgets():
    """Section means of J dw/dt = Kt i - T_dis with a constant T_dis: exact J after M
    read-outs; after a change of J the old value is gone M read-outs later (9.53)."""
    ident = InertiaIdentifier(P.Kt, T1, M, J_init=P.J)
    rng = np.random.default_rng(1)
    w, J_true, out = 100.0, 2.0e-4, []
    for m in range(3 * M):
        if m == 1.5 * M:
            J_true = 5.0e-4
        i = float(rng.normal(0.0, 1.0))
        w += (P.Kt * i - 0.3) / J_true * T1
        out.append(ident.step(w, i))
    assert out[M // 2] == P.J                            # window not full yet: held
    assert out[int(1.5 * M) - 1] == pytest.approx(2.0e-4, rel=1e-9)
    assert out[-1] == pytest.approx(5.0e-4, rel=1e-9)


def test_no_excitation_holds_the_estimate():
    for form in ("torque", "acceleration"):
        ident = InertiaIdentifier(P.Kt, T1, M, J_init=P.J, form=form)
        for m in range(3 * M):
            ident.step(100.0, 1.0)                       # constant speed and current
        assert ident.J == P.J and ident.n_updates == 0


def _quantised_run(form: str, J_true: float = 3.0e-4, q: float = 2 * math.pi / 1024, n: int = 4 * M) -> list:
    """Section means counted from an encoder angle quantised to ``q`` [rad] (read every T1,
    the counter truncates), for J dw/dt = Kt i - T_dis with a random current per section."""
    ident = InertiaIdentifier(P.Kt, T1, M, J_init=P.J, min_excitation=0.0, form=form)
    rng = np.random.default_rng(3)
    theta, w, th_prev, i_prev, out = 0.0, 100.0, 0.0, 0.0, []
    for m in range(n):
        i = float(rng.normal(0.0, 0.5))
        a = (P.Kt * i - 0.3) / J_true
        theta += w * T1 + 0.5 * a * T1 * T1
        w += a * T1
        th = math.floor(theta / q) * q
        # counted section means: their increment pairs with the mean current of the two
        # sections (the STR's triangle weighting of a current constant per section)
        out.append(ident.step((th - th_prev) / T1, 0.5 * (i + i_prev)))
        th_prev, i_prev = th, i
    return out


def test_acceleration_form_is_not_biased_by_the_encoder_quantisation():
    """Errors in variables: the quantisation sits in the acceleration change (the regressor of
    the seed's (9.52)), so the torque form reads low; the same (9.50) least squares with the
    error in acceleration units does not (1024 counts, T1 = 5 ms)."""
    for form in ("torque", "acceleration"):
        assert _quantised_run(form, q=1e-12)[-1] == pytest.approx(3.0e-4, rel=1e-9)
    torque, accel = _quantised_run("torque")[M + 2:], _quantised_run("acceleration")[M + 2:]
    assert np.mean(torque) < 0.95 * 3.0e-4                     # attenuation: 0.92
    assert np.mean(accel) == pytest.approx(3.0e-4, rel=0.015)  # 0.994
    with pytest.raises(ParameterError, match="form"):
        InertiaIdentifier(P.Kt, T1, form="total")


def _switch_run(identify: bool, duration: float = 2.0, switch=(0.6, 1.4)):
    """STR speed loop on the DC motor core (drive_rig.motion_analysis.inertia_switch_run):
    inertia J_n, 3 J_n from 0.6 s, J_n from 1.4 s (a new DCMotor with the other J continues
    from the old one's state); reference 100/200 rad/s square wave, 0.1 s per level; 0.3 N m.
    Returns t, true speed, J_hat, the true inertia."""
    r = inertia_switch_run(duration=duration, switch=switch, identify=identify, dt=T2, K=K, M=M)
    return r["t"], r["omega"], r["J_hat"], r["J_true"]


def test_estimate_follows_the_inertia_between_Jn_and_3Jn():
    t, w, J_hat, J_true = _switch_run(identify=True)
    # stated error: within 5 % of the truth from 0.3 s after each switch (window M T1 = 0.25 s)
    for a, b in ((0.3, 0.6), (0.9, 1.4), (1.7, 2.0)):
        s = (t >= a) & (t < b)
        err = np.abs(J_hat[s] / J_true[s] - 1.0)
        assert err.max() < 0.05, (a, b, err.max())
    # it moves toward the new value within the window
    assert J_hat[int(0.85 / T2)] > 2.5 * P.J
    assert J_hat[int(1.65 / T2)] < 1.3 * P.J


def test_self_tuning_keeps_the_speed_response_at_3Jn():
    """With 3 J_n and fixed (nominal) gains the loop is underdamped; re-designed for J_hat
    (Fig. 9-23) its reference steps look like the nominal ones again."""
    def overshoot(t, w, t0):
        s = (t >= t0) & (t < t0 + 0.1)                   # the 100 -> 200 rad/s step at t0
        return float(w[s].max() - 200.0)

    t, w_str, _, _ = _switch_run(identify=True, duration=1.3)
    _, w_fix, _, _ = _switch_run(identify=False, duration=1.3)
    t0_nom, t0_heavy = 0.4, 1.2                          # steps 100 -> 200 rad/s
    nominal = overshoot(t, w_str, t0_nom)
    assert overshoot(t, w_fix, t0_heavy) > nominal + 5.0
    assert abs(overshoot(t, w_str, t0_heavy) - nominal) < 3.0


def test_errors_are_named():
    with pytest.raises(ParameterError, match="M"):
        InertiaIdentifier(P.Kt, T1, M=1)
    with pytest.raises(ParameterError, match="J_min"):
        InertiaIdentifier(P.Kt, T1, J_init=1.0, J_min=2.0)
    with pytest.raises(InputError, match="i_mean"):
        InertiaIdentifier(P.Kt, T1).step(1.0, math.nan)
