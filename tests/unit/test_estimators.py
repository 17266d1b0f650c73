"""Load-torque observer on a simulated DC machine (exact linear plant written here)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_estimators.load_torque_observer import LoadTorqueObserver, ObserverEstimate

DT = 1e-4


class DCPlant:
    """Exact ZOH DC machine with viscous and (for omega > 0) Coulomb friction and a load.

    ``L di/dt = v - R i - Ke w``; ``J dw/dt = Kt i - B w - T_c - T_L`` (the shaft keeps
    turning forward in these tests, so the Coulomb torque is the constant ``T_c``).
    """

    def __init__(self, p, w0=0.0, dt=DT):
        A = np.array([[-p.R / p.L, -p.Ke / p.L], [p.Kt / p.J, -p.B / p.J]])
        Bm = np.array([[1.0 / p.L, 0.0], [0.0, -1.0 / p.J]])
        M = np.zeros((4, 4))
        M[:2, :2], M[:2, 2:] = A, Bm
        E = expm(M * dt)
        self.Phi, self.Gam = E[:2, :2], E[:2, 2:]
        self.Tc = p.T_coulomb
        self.x = np.array([0.0, w0])

    def step(self, v, T_L):
        assert self.x[1] > 0.0
        self.x = self.Phi @ self.x + self.Gam @ np.array([v, T_L + self.Tc])


@pytest.fixture(scope="module")
def machine():
    return load_machine("festo_emms_as_70").parameters


def _run(plant_params, obs, T_L_fn, t_end, v=150.0, w0=100.0):
    plant = DCPlant(plant_params, w0=w0)
    n = int(round(t_end / DT))
    out = np.zeros((n, 4))  # t, T_L true, T_L est, w est - w
    for k in range(n):
        t = k * DT
        i, w = plant.x
        est = obs.step(float(i), float(w))
        out[k] = (t, T_L_fn(t), est.T_L, est.omega_m - w)
        plant.step(v, T_L_fn(t))
    return out


def test_converges_to_constant_load_within_bandwidth_time(machine):
    bw = 2 * math.pi * 20
    obs = LoadTorqueObserver(machine, DT, bw)
    T0 = 0.3
    t, T, T_hat, dw = _run(machine, obs, lambda t: T0, 0.3).T
    # double pole at -bw: an initial error decays as (1 + bw t) exp(-bw t), 2 % at 5.8/bw
    t2 = 5.8 / bw
    assert np.all(np.abs(T_hat[t > 1.3 * t2] - T0) < 0.03 * T0)
    assert np.all(np.abs(T_hat[t > 0.2] - T0) < 1e-3 * T0)
    assert np.all(np.abs(dw[t > 0.2]) < 1e-3)
    # not before: it is the bandwidth, not an instant answer
    assert abs(T_hat[int(0.5 / bw / DT)] - T0) > 0.3 * T0


def test_tracks_a_load_step_with_the_designed_dynamics(machine):
    bw = 2 * math.pi * 20
    obs = LoadTorqueObserver(machine, DT, bw)
    t_step, T1, T2 = 0.3, 0.2, 0.7
    load = lambda t: T1 if t < t_step else T2  # noqa: E731
    t, T, T_hat, dw = _run(machine, obs, load, 0.5).T
    after = t >= t_step
    tau = t[after] - t_step
    # error dynamics of the observer: e_T(t) = dT (1 + bw t) exp(-bw t)
    expected = T2 - (T2 - T1) * (1 + bw * tau) * np.exp(-bw * tau)
    assert np.max(np.abs(T_hat[after] - expected)) < 0.01 * (T2 - T1)  # 0.23 % here
    assert abs(T_hat[-1] - T2) < 1e-3 * T2


def test_detuned_inertia_still_has_no_steady_state_error(machine):
    # the constant-load model gives zero steady-state error whatever the inertia error
    obs = LoadTorqueObserver(machine.replace(J=1.3 * machine.J), DT, 2 * math.pi * 20)
    t, T, T_hat, _ = _run(machine, obs, lambda t: 0.4, 0.4).T
    assert abs(T_hat[-1] - 0.4) < 2e-3
    # a friction error, on the other hand, goes straight into the estimate
    obs = LoadTorqueObserver(machine.replace(T_coulomb=0.0, T_static=0.0), DT, 2 * math.pi * 20)
    t, T, T_hat, _ = _run(machine, obs, lambda t: 0.4, 0.4).T
    assert T_hat[-1] == pytest.approx(0.4 + machine.T_coulomb, abs=2e-3)


def test_higher_bandwidth_converges_faster(machine):
    slow = _run(machine, LoadTorqueObserver(machine, DT, 2 * math.pi * 10), lambda t: 0.3, 0.1)
    fast = _run(machine, LoadTorqueObserver(machine, DT, 2 * math.pi * 40), lambda t: 0.3, 0.1)
    k = int(0.03 / DT)
    assert abs(fast[k, 2] - 0.3) < 0.2 * abs(slow[k, 2] - 0.3)


def test_bad_inputs_and_parameters(machine):
    obs = LoadTorqueObserver(machine, DT, 2 * math.pi * 20)
    first = obs.step(1.0, 100.0)
    assert isinstance(first, ObserverEstimate)
    assert first == ObserverEstimate(T_L=0.0, omega_m=100.0)  # starts at the measured speed
    with pytest.raises(InputError, match="i_a"):
        obs.step(math.nan, 100.0)
    with pytest.raises(InputError, match="omega_m"):
        obs.step(1.0, math.inf)
    assert obs.step(1.0, 100.0).omega_m == pytest.approx(100.0, abs=1.0)  # state unharmed
    obs.reset()
    assert obs.step(0.0, 5.0) == ObserverEstimate(T_L=0.0, omega_m=5.0)
    with pytest.raises(ParameterError, match="bandwidth"):
        LoadTorqueObserver(machine, DT, -1.0)
    with pytest.raises(ParameterError, match="bandwidth"):
        LoadTorqueObserver(machine, DT, 2e4)
    with pytest.raises(ParameterError, match="dt"):
        LoadTorqueObserver(machine, 0.0, 10.0)
