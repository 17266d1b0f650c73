"""A current-sensor gain of 1-2 % named apart from a nominal model a few percent off (issue 5).

The gain scales every current-proportional term of the voltage equation (R, L: absorbed by
the always-fitted refinement) and the torque seen through the current, but not the back-EMF.
A detuned nominal model moves Ke and Kt alike (one physical constant), so the ratio of the
back-EMF constant seen in the voltage to the torque constant seen in the motion is the
gain's signature, immune to the detuning. Synthetic data: the nominal equations hold exactly,
then a 3 % back-EMF/torque-constant detuning, a 4 % inertia detuning and, or not, the gain.
"""

import pytest

from drive_diagnosis import effects as fx

from test_diagnosis import _named, _synthetic


class _Sum(fx.Effect):
    """Several library signatures added together (the synthetic truth)."""

    def __init__(self, parts):
        self.parts = parts

    def regressors(self, ctx):
        import numpy as np
        out = {}
        for eff, th in self.parts:
            for eq, X in eff.regressors(ctx).items():
                add = X @ np.asarray(th, float)
                out[eq] = out.get(eq, 0.0) + add
        return {eq: v[:, None] for eq, v in out.items()}


def _detuned(kind, gain=None):
    from drive_core.machines import load_machine
    P = load_machine("festo_emms_as_70" if kind == "dc" else "grcar_pmac").parameters
    K = P.Ke if kind == "dc" else P.psi_pm
    parts = [(fx.BackEMF("common"), [0.03 * K]), (fx.Inertia(), [0.04 * P.J])]
    if gain is not None:
        parts.append((fx.SensorGain(), [1.0 - 1.0 / gain]))
    return _synthetic(kind, _Sum(parts), [1.0])


@pytest.mark.parametrize("kind", ["dc", "pmsm"])
@pytest.mark.parametrize("gain", [1.012, 0.985])
def test_small_gain_named_beside_detuning(kind, gain):
    named = _named(_detuned(kind, gain))
    assert set(named) == {"current_sensor_gain"}, named.keys()
    _, _, params = named["current_sensor_gain"]
    assert params["gain"] == pytest.approx(gain, abs=0.002)


@pytest.mark.parametrize("kind", ["dc", "pmsm"])
def test_detuning_alone_is_not_a_gain(kind):
    assert _named(_detuned(kind)) == {}


def test_gain_tolerance_is_below_one_percent():
    assert 0.0 < fx.GAIN_TOLERANCE < 0.01
