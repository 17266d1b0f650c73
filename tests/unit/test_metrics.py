"""drive_rig.metrics against analytic first- and second-order step responses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_rig import metrics


def first_order(t, tau, k=1.0):
    return k * (1.0 - np.exp(-np.asarray(t) / tau))


def second_order(t, zeta, wn, k=1.0):
    """Unit-step response of k wn^2 / (s^2 + 2 zeta wn s + wn^2), 0 < zeta < 1."""
    t = np.asarray(t, dtype=float)
    wd = wn * math.sqrt(1 - zeta ** 2)
    phi = math.acos(zeta)
    return k * (1.0 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta ** 2) * np.sin(wd * t + phi))


def analytic_second_order(zeta, wn, band=0.02):
    """Exact rise (10-90 %) and settling times by root finding on the closed form."""
    wd = wn * math.sqrt(1 - zeta ** 2)
    tp = math.pi / wd
    f = lambda t, lvl: float(second_order(t, zeta, wn)) - lvl  # noqa: E731
    t10 = brentq(f, 1e-12, tp, args=(0.1,))
    t90 = brentq(f, 1e-12, tp, args=(0.9,))
    # settling: the last time |y - 1| = band; between extrema k pi / wd the error is monotone
    err = lambda t: abs(float(second_order(t, zeta, wn)) - 1.0) - band  # noqa: E731
    lobes = [k for k in range(1, 200) if err(k * math.pi / wd) > 0]
    if lobes:
        ts = brentq(err, lobes[-1] * math.pi / wd, (lobes[-1] + 1) * math.pi / wd)
    else:  # overshoot inside the band: settled on the way up
        ts = brentq(f, 1e-12, tp, args=(1.0 - band,))
    return {"rise": t90 - t10, "settling": ts, "peak_time": tp,
            "overshoot": 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))}


def test_first_order_exact():
    tau = 0.02
    t = np.linspace(0, 0.4, 400_001)
    m = metrics.step_metrics(t, first_order(t, tau, 3.0), reference=3.0, final=3.0, initial=0.0)
    assert m.rise_time == pytest.approx(tau * math.log(9), rel=1e-4)
    assert m.settling_time == pytest.approx(tau * math.log(50), rel=1e-4)
    assert m.delay_time == pytest.approx(tau * math.log(2), rel=1e-4)
    assert m.overshoot_percent == 0.0
    assert m.steady_state_error == 0.0 and m.settled


@pytest.mark.parametrize("zeta", [0.2, 0.41, 0.6, 0.8])
def test_second_order_against_analytic(zeta):
    wn = 709.0
    a = analytic_second_order(zeta, wn)
    t = np.linspace(0, 12 / (zeta * wn), 200_001)
    m = metrics.step_metrics(t, second_order(t, zeta, wn), initial=0.0, final=1.0)
    assert m.overshoot_percent == pytest.approx(a["overshoot"], rel=1e-4)
    assert m.peak_time == pytest.approx(a["peak_time"], rel=1e-3)
    assert m.rise_time == pytest.approx(a["rise"], rel=1e-4)
    assert m.settling_time == pytest.approx(a["settling"], rel=1e-3)


def test_final_value_from_last_ten_percent_without_hints():
    t = np.linspace(0, 0.3, 30_001)
    y = first_order(t, 0.01, 2.0)
    m = metrics.step_metrics(t, y)
    assert m.final_value == pytest.approx(2.0, rel=1e-9)
    assert m.initial_value == 0.0


def test_noise_robustness():
    """1 % noise: estimates within a few percent; final value to about sigma/sqrt(n)."""
    zeta, wn, step = 0.41, 709.0, 150.0
    a = analytic_second_order(zeta, wn)
    rng = np.random.default_rng(1)
    t = np.arange(0, 0.06, 1e-5)
    y = 20.0 + step * second_order(t, zeta, wn) + rng.normal(0, 0.01 * step, len(t))
    m = metrics.step_metrics(t, y, smooth=15, initial=20.0, reference=170.0)
    n_tail = int(math.ceil(0.1 * len(t)))
    assert m.final_value == pytest.approx(170.0, abs=4 * 0.01 * step / math.sqrt(n_tail))
    assert m.steady_state_error == pytest.approx(0.0, abs=0.1)
    assert m.noise_std == pytest.approx(0.01 * step, rel=0.1)
    assert m.rise_time == pytest.approx(a["rise"], rel=0.05)
    assert m.overshoot_percent == pytest.approx(a["overshoot"], abs=1.5)
    # the lobe after the analytic settling time peaks at 1.5 % error: noise can push it
    # over the 2 % band, which moves the settling time by up to half a period (pi/wd)
    half_period = math.pi / (wn * math.sqrt(1 - zeta ** 2))
    assert a["settling"] - 0.1 * half_period < m.settling_time < a["settling"] + 1.1 * half_period
    # the same signal without smoothing: noise (1 %) inside the 2 % band; still sane
    raw = metrics.step_metrics(t, y, initial=20.0)
    assert raw.rise_time == pytest.approx(a["rise"], rel=0.1)


def test_pre_step_samples_give_initial_value_and_dead_time():
    tau, t_step, delay = 0.01, 0.05, 0.004
    t = np.linspace(0, 0.2, 20_001)
    y = np.where(t < t_step + delay, 5.0, 5.0 - 2.0 * (1 - np.exp(-(t - t_step - delay) / tau)))
    m = metrics.step_metrics(t, y, t_step=t_step)
    assert m.initial_value == 5.0 and m.step_size == pytest.approx(-2.0, rel=1e-3)
    assert m.dead_time == pytest.approx(delay + tau * -math.log(1 - 0.02), abs=2e-5)
    assert m.delay_time == pytest.approx(delay + tau * math.log(2), rel=1e-3)
    assert m.rise_time == pytest.approx(tau * math.log(9), rel=1e-3)
    # a falling step normalised upwards: no overshoot (the tail mean is a hair above the
    # asymptote the exponential still approaches)
    assert m.overshoot_percent == pytest.approx(0.0, abs=1e-3)


def test_unsettled_and_unreached():
    t = np.linspace(0, 0.05, 5001)
    y = first_order(t, 0.1)  # reaches only 39 %
    m = metrics.step_metrics(t, y, final=1.0, initial=0.0)
    assert math.isnan(m.rise_time) and math.isnan(m.settling_time) and not m.settled


def test_step_metrics_errors():
    t = np.linspace(0, 1, 100)
    with pytest.raises(InputError, match="no step"):
        metrics.step_metrics(t, np.ones_like(t))
    with pytest.raises(InputError, match="strictly increasing"):
        metrics.step_metrics(t[::-1], t)
    with pytest.raises(InputError, match="not finite at sample 3"):
        metrics.step_metrics(t, np.where(np.arange(100) == 3, np.nan, t))
    with pytest.raises(InputError, match="differ in length"):
        metrics.step_metrics(t, t[:-1])


def test_seed002_transfer_function_literal_values():
    p = load_machine("festo_emms_as_70_seed").parameters
    num, den = metrics.seed002_transfer_function(p)
    np.testing.assert_allclose(num, [p.Kt])
    np.testing.assert_allclose(den, [p.J * p.L, p.J * p.R + p.B * p.L, p.B * p.R + p.Ke * p.Kt])
    so = metrics.second_order_parameters(num, den)
    assert so["omega_n"] == pytest.approx(709.3, abs=0.5)
    assert so["zeta"] == pytest.approx(0.406, abs=0.002)
    assert so["dc_gain"] == pytest.approx(p.Kt / (p.B * p.R + p.Ke * p.Kt))
    m = metrics.transfer_function_metrics(num, den, 0.05)
    a = analytic_second_order(so["zeta"], so["omega_n"])
    assert m.overshoot_percent == pytest.approx(so["overshoot_percent"], rel=1e-4)
    assert m.overshoot_percent == pytest.approx(a["overshoot"], rel=1e-4)
    assert m.rise_time == pytest.approx(a["rise"], rel=1e-3)
    assert m.settling_time == pytest.approx(a["settling"], rel=2e-3)
    assert m.final_value == pytest.approx(so["dc_gain"])
    # the seed's own model: a rise time of about 2 ms, not the 0.09 s it claims
    assert 1e-3 < m.rise_time < 3e-3
    assert m.noise_std == 0.0 and m.reference is None


def test_pid_and_closed_loop_transfer_function():
    p = load_machine("festo_emms_as_70").parameters
    gains = {"Kp": 0.05, "Ki": 2.0, "Kd": 1e-4, "Tf": 1e-3}
    num, den = metrics.seed002_transfer_function(p, "closed", gains)
    # frequency response equals C G / (1 + C G) computed directly
    for w in (1.0, 30.0, 700.0, 5e3):
        s = 1j * w
        G = p.Kt / (p.J * p.L * s ** 2 + (p.J * p.R + p.B * p.L) * s + p.B * p.R + p.Ke * p.Kt)
        C = gains["Kp"] + gains["Ki"] / s + gains["Kd"] * s / (gains["Tf"] * s + 1)
        want = C * G / (1 + C * G)
        assert np.polyval(num, s) / np.polyval(den, s) == pytest.approx(want, rel=1e-9)
    m = metrics.transfer_function_metrics(num, den, 2.0, reference=1.0)
    assert m.final_value == pytest.approx(1.0) and m.steady_state_error == pytest.approx(0.0)
    # PI without derivative, gains as an object; Tf absent
    class Gains:
        Kp, Ki = 0.05, 2.0
    num2, den2 = metrics.seed002_transfer_function(p, "closed", Gains())
    assert len(den2) == 4
    # P only: no integrator, steady-state error remains
    num3, den3 = metrics.seed002_transfer_function(p, "closed", {"Kp": 0.05})
    m3 = metrics.transfer_function_metrics(num3, den3, 1.0, reference=1.0)
    assert m3.steady_state_error > 0.01
    np.testing.assert_allclose(metrics.pid_transfer_function(2.0)[0], [2.0])


def test_transfer_function_errors():
    p = load_machine("festo_emms_as_70").parameters
    with pytest.raises(ParameterError, match="kind"):
        metrics.seed002_transfer_function(p, "half")
    with pytest.raises(ParameterError, match="gains"):
        metrics.seed002_transfer_function(p, "closed")
    with pytest.raises(InputError, match="not stable"):
        metrics.transfer_function_metrics([1.0], [1.0, -1.0], 1.0)
    with pytest.raises(InputError, match="improper"):
        metrics.transfer_function_step([1.0, 0.0, 0.0], [1.0, 1.0], 1.0)


def test_plot_step_comparison(tmp_path):
    from drive_rig import plots

    p = load_machine("festo_emms_as_70_seed").parameters
    num, den = metrics.seed002_transfer_function(p)
    tp, yp = metrics.transfer_function_step(num, den, 0.03, amplitude=100.0)
    t = np.arange(0, 0.03, 1e-4)
    y = np.interp(t, tp, yp) + np.random.default_rng(0).normal(0, 1.0, len(t))
    mm = metrics.step_metrics(t, y, smooth=5)
    mp = metrics.transfer_function_metrics(num, den, 0.03, amplitude=100.0)
    out = plots.plot_step_comparison(t, y, tp, yp, tmp_path / "step.png", measured_metrics=mm,
                                     predicted_metrics=mp, reference=mp.final_value,
                                     settling_band=0.02)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    assert "rise" in mm.summary("rad/s")
