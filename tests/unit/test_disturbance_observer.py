"""Disturbance observer, seed 001 eqs. (9.38)-(9.40), on the rig's DC plant core."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_estimators.disturbance_observer import DisturbanceObserver
from drive_plant.dc_plant import DCDrivePlant

DT = 1e-4
SPEC = load_machine("festo_emms_as_70")
P = SPEC.parameters


def test_constant_inputs_converge_to_Kt_i_with_the_filter_pole():
    """Steady state of (9.39): T_dis = K_tn i; a step of K_tn i is followed as 1 - exp(-g t)."""
    g = 500.0
    dob = DisturbanceObserver(P.J, P.Kt, g, DT)
    n = 400
    T = np.array([dob.step(2.0, 100.0) for _ in range(n)])
    t = np.arange(n) * DT
    # the ZOH filter: T_k = K i (1 - exp(-g t_k)) exactly, for a constant speed
    np.testing.assert_allclose(T, P.Kt * 2.0 * (1.0 - np.exp(-g * t)), rtol=1e-9, atol=1e-12)


def test_nominal_model_gives_zero_disturbance_during_acceleration():
    """On the exact nominal mechanics (no load) the DOB reads 0 however the speed changes:
    the g J_n omega paths cancel the inertial torque (Fig. 9-19)."""
    dob = DisturbanceObserver(P.J, P.Kt, 1000.0, DT)
    w, out = 0.0, []
    for k in range(2000):
        i = 1.0 if (k // 300) % 2 == 0 else -0.5
        out.append(dob.estimate(w))
        dob.update(i)
        w += P.Kt * i / P.J * DT          # exact for the held current
    assert max(abs(x) for x in out) < 1e-9


def test_estimates_load_plus_friction_on_the_dc_plant():
    """Open-loop 200 V on the plant, load step 1 N m: T_dis -> T_L + B w + T_c (eq. (9.38))."""
    plant = DCDrivePlant(SPEC, DT)
    dob = DisturbanceObserver(P.J, P.Kt, 2 * math.pi * 100.0, DT)
    est, truth = [], []
    for k in range(4000):
        m = plant.measure()
        est.append(dob.step(m.i_a, m.omega_m))
        tr = plant.truth()
        truth.append(tr.T_L + P.B * tr.omega_m + P.T_coulomb)
        plant.step(200.0, 1.0 if k * DT >= 0.2 else 0.0)
    est, truth = np.array(est), np.array(truth)
    for a, b in ((0.15, 0.2), (0.35, 0.4)):
        s = slice(int(a / DT), int(b / DT))
        assert abs(est[s].mean() - truth[s].mean()) < 0.02, (a, est[s].mean(), truth[s].mean())
    # the load step is followed with the filter's time constant 1/g = 1.6 ms
    k5 = int(0.21 / DT)
    assert abs(est[k5] - truth[k5]) < 0.05


def test_errors_are_named():
    with pytest.raises(ParameterError, match="g"):
        DisturbanceObserver(P.J, P.Kt, 2e4, DT)
    with pytest.raises(ParameterError, match="J_n"):
        DisturbanceObserver(-1.0, P.Kt, 100.0, DT)
    dob = DisturbanceObserver(P.J, P.Kt, 100.0, DT)
    with pytest.raises(InputError, match="omega_m"):
        dob.step(1.0, math.nan)
    with pytest.raises(InputError, match="update"):
        DisturbanceObserver(P.J, P.Kt, 100.0, DT).update(1.0)
