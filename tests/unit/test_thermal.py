"""Unit tests of the two-node stator/rotor thermal network (drive_plant.thermal, seed 000 eq. (2))."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from drive_core.errors import InputError, ParameterError
from drive_core.im_params import ALPHA_ALUMINIUM, ALPHA_COPPER, ThermalParams
from drive_core.machines import load_machine
from drive_plant.induction_motor import steady_state
from drive_plant.thermal import ThermalNetwork, iron_losses, resistance

W_S = 2.0 * math.pi * 50.0
W_M = 1420.0 * 2.0 * math.pi / 60.0
W_R = W_S - 2.0 * W_M


@pytest.fixture(scope="module")
def par():
    return load_machine("aeg_eam90sy4").parameters


@pytest.fixture(scope="module")
def rated_currents(par):
    """|i_s|^2, |i_r|^2 at the rated point (hot resistances, see the machine file)."""
    ss = steady_state(par, math.sqrt(2) * 400 / math.sqrt(3), W_S, W_M, Rs=9.68, Rr=5.99)
    return abs(ss.I_s) ** 2, abs(ss.I_r) ** 2


def linear_matrices(th: ThermalParams, w_m: float):
    Gs, Gr, Gsr = th.conductances(w_m)
    G = np.array([[Gs + Gsr, -Gsr], [-Gsr, Gr + Gsr]])
    C = np.diag([th.C_s, th.C_r])
    return G, C, Gs, Gr


def test_resistance_laws():
    assert ALPHA_COPPER == 0.00393 and ALPHA_ALUMINIUM == 0.00403
    th = ThermalParams()
    assert th.alpha_s == ALPHA_COPPER and th.alpha_r == ALPHA_ALUMINIUM
    assert resistance(7.5, ALPHA_COPPER, 95.0) == pytest.approx(7.5 * (1 + 0.00393 * 75), rel=1e-15)
    assert resistance(4.5, ALPHA_ALUMINIUM, 120.0) == pytest.approx(4.5 * 1.403, rel=1e-15)
    net = ThermalNetwork(th, 7.5, 4.5, theta_s=95.0, theta_r=-20.0)
    assert net.Rs == pytest.approx(7.5 * (1 + 0.00393 * 75.0), rel=1e-14)
    assert net.Rr == pytest.approx(4.5 * (1 - 0.00403 * 40.0), rel=1e-14)
    # copper: +39.3 % per 100 K
    assert resistance(1.0, ALPHA_COPPER, 120.0) / resistance(1.0, ALPHA_COPPER, 20.0) == pytest.approx(1.393)


def test_losses_joule_hysteresis_eddy():
    th = ThermalParams()
    Fs1, Fr1 = iron_losses(th, 100.0, 10.0)
    Fs2, Fr2 = iron_losses(th, 200.0, 20.0)
    assert Fs1 == pytest.approx(th.k_Hs * 100 + th.k_Fs * 1e4)
    # doubling f doubles the hysteresis part and quadruples the eddy part
    assert Fs2 == pytest.approx(2 * th.k_Hs * 100 + 4 * th.k_Fs * 1e4)
    assert Fr2 == pytest.approx(2 * th.k_Hr * 10 + 4 * th.k_Fr * 100)
    assert iron_losses(th, -100.0, -10.0) == (Fs1, Fr1)
    net = ThermalNetwork(th, 7.5, 4.5)
    u = net.inputs(4.0, 9.0, 100.0, 10.0, 50.0)
    Ps, Pr = net.losses(70.0, 80.0, u)
    assert Ps == pytest.approx(1.5 * 7.5 * (1 + 0.00393 * 50) * 4.0 + Fs1)
    assert Pr == pytest.approx(1.5 * 4.5 * (1 + 0.00403 * 60) * 9.0 + Fr1)
    # stator iron loss of the default set: 45 W at 50 Hz, 60 % hysteresis
    Fs, _ = iron_losses(th, W_S, 0.0)
    assert Fs == pytest.approx(45.0, rel=0.01)
    assert th.k_Hs * W_S / Fs == pytest.approx(0.6, abs=0.01)


def test_conductances_grow_with_speed():
    th = ThermalParams()
    assert th.conductances(0.0) == (th.G_s0, th.G_r0, th.G_sr0)
    Gs, Gr, Gsr = th.conductances(100.0)
    assert Gs == pytest.approx(th.G_s0 * (1 + th.b_s * 100))
    assert Gr == pytest.approx(th.G_r0 * (1 + th.b_r * 100))
    assert Gsr == pytest.approx(th.G_sr0 * (1 + th.b_sr * 100))
    assert th.conductances(-100.0) == th.conductances(100.0)
    # the same losses heat a slow machine more
    net = ThermalNetwork(th, 7.5, 4.5)
    hot = net.steady_state(net.inputs(12.0, 8.0, W_S, 10.0, 10.0))
    cool = net.steady_state(net.inputs(12.0, 8.0, W_S, 10.0, 150.0))
    assert hot[0] > cool[0] + 20.0 and hot[1] > cool[1] + 20.0


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_steady_state_vs_linear_network(alpha):
    """Steady state = solution of G (theta - theta_a) = P; with the resistance laws the
    losses are those at the steady temperatures (the derivatives vanish there)."""
    th = ThermalParams().replace(alpha_s=ALPHA_COPPER * alpha, alpha_r=ALPHA_ALUMINIUM * alpha)
    net = ThermalNetwork(th, 7.5, 4.5)
    u = net.inputs(11.7, 7.4, W_S, W_R, W_M, theta_a=25.0)
    ts, tr = net.steady_state(u)
    G, C, _, _ = linear_matrices(th, W_M)
    P = np.array(net.losses(ts, tr, u))
    ref = 25.0 + np.linalg.solve(G, P)
    assert (ts, tr) == pytest.approx(tuple(ref), rel=1e-12)
    assert net.derivatives(ts, tr, u) == pytest.approx((0.0, 0.0), abs=1e-12)
    if alpha == 0.0:
        # hand solution of the 2x2 network with constant losses
        Gs, Gr, Gsr = th.conductances(W_M)
        Ps, Pr = P
        det = (Gs + Gsr) * (Gr + Gsr) - Gsr ** 2
        assert ts - 25.0 == pytest.approx(((Gr + Gsr) * Ps + Gsr * Pr) / det, rel=1e-12)
        assert tr - 25.0 == pytest.approx((Gsr * Ps + (Gs + Gsr) * Pr) / det, rel=1e-12)
    # a step of 10^6 s reaches it
    net.step(1e6, 11.7, 7.4, W_S, W_R, W_M, theta_a=25.0)
    assert (net.theta_s, net.theta_r) == pytest.approx((ts, tr), rel=1e-10)


def test_step_is_exact_for_any_step_size(rated_currents):
    """One 4000 s step = 4000 steps of 1 s = expm of the linear system = solve_ivp of eq. (2)."""
    th = ThermalParams()
    is2, ir2 = rated_currents
    args = (is2, ir2, W_S, W_R, W_M)
    big = ThermalNetwork(th, 7.5, 4.5128)
    big.step(4000.0, *args)
    small = ThermalNetwork(th, 7.5, 4.5128)
    for _ in range(4000):
        small.step(1.0, *args)
    assert (small.theta_s, small.theta_r) == pytest.approx((big.theta_s, big.theta_r), rel=1e-11)
    # reference: the nonlinear-looking right-hand side integrated by scipy
    ref = ThermalNetwork(th, 7.5, 4.5128)
    u = ref.inputs(*args)
    sol = solve_ivp(lambda t, y: ref.derivatives(y[0], y[1], u), (0.0, 4000.0), [20.0, 20.0],
                    method="LSODA", rtol=1e-11, atol=1e-11)
    assert (big.theta_s, big.theta_r) == pytest.approx(tuple(sol.y[:, -1]), rel=1e-8)
    # and the matrix exponential of the affine system
    a11, a12, a21, a22, b1, b2 = ref._linear(u)
    M = np.zeros((3, 3))
    M[:2, :2] = [[a11, a12], [a21, a22]]
    M[:2, 2] = [b1, b2]
    x = expm(M * 4000.0) @ np.array([20.0, 20.0, 1.0])
    assert (big.theta_s, big.theta_r) == pytest.approx(tuple(x[:2]), rel=1e-11)


def test_derivatives_match_finite_differences():
    th = ThermalParams()
    rng = np.random.default_rng(2)
    for _ in range(10):
        t0 = tuple(rng.uniform(0, 120, 2))
        args = (rng.uniform(0, 50), rng.uniform(0, 50), rng.uniform(0, 400), rng.uniform(0, 50),
                rng.uniform(0, 200))
        d = ThermalNetwork(th, 7.5, 4.5, *t0).derivatives(*t0, ThermalNetwork(th, 7.5, 4.5).inputs(*args))

        def fd(h):
            net = ThermalNetwork(th, 7.5, 4.5, *t0)
            net.step(h, *args)
            return np.array([(net.theta_s - t0[0]) / h, (net.theta_r - t0[1]) / h])

        rich = 2.0 * fd(5e-3) - fd(1e-2)         # Richardson: O(h^2)
        assert d == pytest.approx(tuple(rich), rel=1e-6, abs=1e-9)


def test_time_constants():
    """Eigenvalues = those of C^-1 G; tight coupling gives the one-body (C_s + C_r)/(G_s + G_r)."""
    th = ThermalParams().replace(alpha_s=0.0, alpha_r=0.0)
    net = ThermalNetwork(th, 7.5, 4.5)
    u = net.inputs(0.0, 0.0, 0.0, 0.0, W_M)
    G, C, Gs, Gr = linear_matrices(th, W_M)
    lam = np.sort(np.linalg.eigvals(-np.linalg.solve(C, G)).real)
    assert net.eigenvalues(u) == pytest.approx(tuple(lam), rel=1e-12)
    tau_fast, tau_slow = net.time_constants(u)
    assert 900.0 < tau_slow < 2500.0 and tau_fast < 0.3 * tau_slow
    tight = ThermalNetwork(th.replace(G_sr0=1e4), 7.5, 4.5)
    _, tau1 = tight.time_constants(u)
    assert tau1 == pytest.approx((th.C_s + th.C_r) / (Gs + Gr), rel=1e-3)
    # step response of the tightly coupled network: 1 - 1/e of the final rise after tau
    u_heat = tight.inputs(10.0, 0.0, 0.0, 0.0, W_M)
    final = tight.steady_state(u_heat)[0] - 20.0
    tight.step(tau1, 10.0, 0.0, 0.0, 0.0, W_M)
    assert (tight.theta_s - 20.0) / final == pytest.approx(1.0 - math.exp(-1.0), rel=2e-3)


def test_default_set_rated_heating(rated_currents):
    """~60-80 K stator rise after 4000 s at rated load; 4000 s is close to thermal balance
    (seed 000: 'a period that in the thermal tests proved to be sufficient')."""
    th = ThermalParams()
    is2, ir2 = rated_currents
    net = ThermalNetwork(th, 7.5, 4.5128)
    for _ in range(40):                      # 100 s thermal steps, slower than any electrical one
        net.step(100.0, is2, ir2, W_S, W_R, W_M)
    rise_s = net.theta_s - th.T_ambient
    assert 60.0 < rise_s < 80.0
    assert net.theta_r > net.theta_s         # the cage runs hotter than the winding
    final = net.steady_state(net.inputs(is2, ir2, W_S, W_R, W_M))[0] - th.T_ambient
    assert rise_s > 0.9 * final
    assert net.Rs == pytest.approx(7.5 * (1 + ALPHA_COPPER * rise_s))


def test_bad_inputs():
    th = ThermalParams()
    with pytest.raises(ParameterError, match="Rs_ref"):
        ThermalNetwork(th, -1.0, 4.5)
    net = ThermalNetwork(th, 7.5, 4.5)
    with pytest.raises(InputError, match="dt"):
        net.step(0.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    with pytest.raises(InputError, match="is_sq"):
        net.step(1.0, float("nan"), 1.0, 0.0, 0.0, 0.0)
    with pytest.raises(InputError, match="runaway"):
        net.steady_state(net.inputs(1e6, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ParameterError, match="C_s"):
        ThermalParams.from_mapping({"C_s": 0.0}, "thermal")
