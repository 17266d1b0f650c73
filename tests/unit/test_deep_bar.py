"""Unit tests of the deep-bar model (drive_plant.deep_bar, seed 000 §III.B, eqs. (3)-(4), Fig. 3-4)."""

from __future__ import annotations


import numpy as np
import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.im_params import ALPHA_ALUMINIUM, MU0, BoucherotBar, DeepBarRotorParams, LadderParams
from drive_plant.deep_bar import (CL, CR, F_FIT, PRL, DeepBarRotor, analytical_impedance,
                                  analytical_RL, dc_values, deep_bar_figure, fit_error,
                                  fit_ladder, ladder_impedance, ladder_RL, rotor_parameters)

BAR = BoucherotBar()


@pytest.fixture(scope="module")
def fit3():
    return fit_ladder(BAR)


@pytest.fixture(scope="module")
def fit1():
    return fit_ladder(BAR, sections=1)


# -------------------------------------------------------------- analytical
def test_low_frequency_limit_is_dc_resistance_and_inductance():
    R_dc, L_dc = dc_values(BAR)
    assert R_dc == pytest.approx(1.0 / (BAR.sigma_ref * BAR.area), rel=1e-12)
    R, L = analytical_RL([1e-3, 0.01], BAR)
    assert R[0] == pytest.approx(R_dc, rel=1e-9)
    assert L[0] == pytest.approx(L_dc, rel=2e-4)        # quadrature vs layer solution
    assert R[1] == pytest.approx(R_dc, rel=1e-6)
    assert L[1] == pytest.approx(L_dc, rel=2e-4)


def test_rectangular_bar_matches_closed_form():
    """Constant width: Z = k/(sigma b) coth(k h), k = sqrt(j omega mu0 sigma) (Alger)."""
    b, h = 3e-3, 15e-3
    rect = BoucherotBar(b_top=b, h_top=4e-3, b_neck=b, h_neck=3e-3, b_bottom_upper=b,
                        b_bottom_lower=b, h_bottom=8e-3)
    f = np.array([1.0, 10.0, 50.0, 200.0, 1000.0])
    w = 2 * np.pi * f
    k = np.sqrt(1j * w * MU0 * rect.sigma_ref)
    Z_ref = k / (rect.sigma_ref * b) / np.tanh(k * h)
    Z = analytical_impedance(f, rect)
    assert np.max(np.abs(Z / Z_ref - 1.0)) < 1e-9
    # DC inductance of a rectangular bar: mu0 h / (3 b)
    assert analytical_RL(1e-4, rect)[1][0] == pytest.approx(MU0 * h / (3 * b), rel=1e-6)


def test_resistance_rises_and_inductance_falls_with_frequency():
    f = np.geomspace(0.5, 100.0, 50)
    R, L = analytical_RL(f, BAR)
    assert np.all(np.diff(R) > 0.0) and np.all(np.diff(L) < 0.0)
    R_dc, L_dc = dc_values(BAR)
    R50, L50 = analytical_RL(50.0, BAR)
    assert R50[0] / R_dc > 1.2 and L50[0] / L_dc < 0.95     # a real deep-bar effect at start
    # near synchronism (rated slip frequency 2.7 Hz) the bar is practically DC
    R3, L3 = analytical_RL(2.67, BAR)
    assert R3[0] / R_dc - 1.0 < 2e-3 and 1.0 - L3[0] / L_dc < 1e-3


def test_temperature_scales_like_frequency():
    """Z(f; theta) = k Z(f/k; T_ref), k = 1 + alpha (theta - T_ref): the conductivity falls."""
    k = 1.0 + ALPHA_ALUMINIUM * 80.0
    f = np.array([5.0, 50.0, 100.0])
    hot = analytical_impedance(f, BAR, theta=100.0)
    assert hot == pytest.approx(k * analytical_impedance(f / k, BAR), rel=1e-12)
    assert dc_values(BAR, 100.0)[0] == pytest.approx(k * dc_values(BAR)[0], rel=1e-12)
    # less skin effect when hot
    assert hot[1].real / dc_values(BAR, 100.0)[0] < analytical_RL(50.0, BAR)[0][0] / dc_values(BAR)[0]


# ------------------------------------------------------------------- ladder
def test_ladder_dc_is_parallel_resistances_and_hf_limit():
    lad = LadderParams()
    Z0 = ladder_impedance(lad, 0.0)[0]
    assert Z0.real == pytest.approx(1.0 / sum(1.0 / r for r in lad.resistances), rel=1e-12)
    assert Z0.imag == 0.0
    assert ladder_impedance(lad, 1e9)[0].real == pytest.approx(lad.R1a, rel=1e-3)
    # a one-section pi by hand: R1a || (j w L + R1b)
    R1a, R1b, L1 = 2.0, 3.0, 0.01
    w = 2 * np.pi * 7.0
    zb = 1j * w * L1 + R1b
    assert ladder_impedance(((R1a, R1b), (L1,)), 7.0)[0] == pytest.approx(R1a * zb / (R1a + zb))
    with pytest.raises(ParameterError):
        ladder_impedance(((1.0,), (1.0,)), 1.0)


def test_error_function_eq4():
    f = np.array([1.0, 2.0])
    Za = np.array([1 + 2j, 3 + 4j])
    Zc = np.array([1.5 + 2j, 3 + 3j])
    expected = 1.0 ** -CR * 0.25 + PRL * 2.0 ** -CL * 1.0
    assert fit_error(Za, Zc, f) == pytest.approx(expected, rel=1e-14)
    assert (CR, CL, PRL) == (2.0, 2.5, 100.0)


def test_three_section_fit_is_accurate_and_beats_one_section(fit3, fit1):
    assert fit3.sections == 3 and isinstance(fit3.params, LadderParams)
    assert fit3.residual < 1e-5                 # measured 4.9e-7 (normalised sqrt of eq. (4))
    assert fit3.max_rel_R < 1e-3 and fit3.max_rel_L < 1e-3
    assert fit1.residual > 100.0 * fit3.residual
    assert fit1.max_rel_R > 0.02                # a single section cannot follow Rr(f)
    # the fit holds over the plotted band too, and at DC
    f = np.linspace(0.5, 100.0, 200)
    Ra, La = analytical_RL(f, BAR)
    Rl, Ll = ladder_RL(fit3.params, f)
    assert np.max(np.abs(Rl / Ra - 1)) < 1e-3 and np.max(np.abs(Ll / La - 1)) < 1e-3
    Rdc, Ldc = dc_values(BAR)
    assert ladder_RL(fit3.params, 0.0)[0][0] == pytest.approx(Rdc, rel=1e-3)


def test_stored_default_ladder_is_the_fit(fit3):
    stored = LadderParams()
    Zs = ladder_impedance(stored, F_FIT)
    Za = analytical_impedance(F_FIT, BAR)
    assert np.max(np.abs(Zs / Za - 1.0)) < 1e-3
    assert np.max(np.abs(Zs / ladder_impedance(fit3.params, F_FIT) - 1.0)) < 1e-3


def test_ladder_follows_temperature(fit3):
    f = np.array([1.0, 20.0, 50.0, 100.0])
    for theta in (-20.0, 100.0, 150.0):
        Zl = ladder_impedance(fit3.params, f, theta=theta)
        Za = analytical_impedance(f, BAR, theta=theta)
        assert np.max(np.abs(Zl / Za - 1.0)) < 2e-3


# ------------------------------------------------------ rotor-branch mapping
def test_rotor_parameters_at_slip_frequency_and_temperature():
    Rr0, Llr0 = 4.5128, 0.025
    rot = DeepBarRotor(Rr0, Llr0)
    Rr, Llr = rot(0.0, 20.0)
    assert Rr == pytest.approx(Rr0, rel=1e-9) and Llr == pytest.approx(Llr0, rel=1e-9)
    # DC at 100 degC: aluminium law
    assert rot(0.0, 100.0)[0] == pytest.approx(Rr0 * (1 + ALPHA_ALUMINIUM * 80), rel=1e-9)
    assert rot(0.0, 100.0)[1] == pytest.approx(Llr0, rel=1e-9)
    # 50 Hz (start): the bar share follows the analytical ratio
    sh = DeepBarRotorParams()
    R_an, L_an = analytical_RL(50.0, BAR)
    Rdc, Ldc = dc_values(BAR)
    R50, L50 = rot(50.0, 20.0)
    assert R50 == pytest.approx(Rr0 * (1 - sh.share_R + sh.share_R * R_an[0] / Rdc), rel=1e-3)
    assert L50 == pytest.approx(Llr0 * (1 - sh.share_L + sh.share_L * L_an[0] / Ldc), rel=1e-3)
    assert R50 > 1.15 * Rr0 and L50 < 0.97 * Llr0
    assert rot(-50.0, 20.0) == rot(50.0, 20.0)
    # monotonic in slip frequency
    fs = np.linspace(0, 100, 30)
    vals = np.array([rot(x, 80.0) for x in fs])
    assert np.all(np.diff(vals[:, 0]) > 0) and np.all(np.diff(vals[:, 1]) < 0)
    assert rotor_parameters(50.0, 20.0, Rr0, Llr0) == pytest.approx((R50, L50))
    with pytest.raises(InputError):
        rot(float("nan"), 20.0)
    with pytest.raises(ParameterError):
        DeepBarRotor(-1.0, 0.02)
    with pytest.raises(ParameterError, match="share_R"):
        DeepBarRotorParams.from_mapping({"share_R": 1.5}, "rotor")


def test_geometry_validation_and_width():
    assert BAR.width(0.0) == BAR.b_top
    assert BAR.width(BAR.h_top + 0.5 * BAR.h_neck) == BAR.b_neck
    assert BAR.width(BAR.depth) == pytest.approx(BAR.b_bottom_lower)
    with pytest.raises(ParameterError, match="b_neck"):
        BoucherotBar.from_mapping({"b_neck": -1e-3}, "bar")
    with pytest.raises(InputError):
        analytical_impedance(-1.0)


def test_fig4(tmp_path, fit3, fit1):
    out = tmp_path / "fig4.png"
    shown = deep_bar_figure(out, fit=fit3, single=fit1)
    assert shown is fit3
    assert out.exists() and out.stat().st_size > 10_000
