"""Seed 000 section VI.A (Fig. 9) on the induction-motor rig: energy meter vs plain limiter.

Scenario ``im_protection``: 1000 r/min target (ramp 0.2 -> 0.5 s), a dynamo on a resistor
bank (torque proportional to speed, 12 N m at the target, 1.8 x rated torque) switched in
at 0.1 s. Both variants run composed once (about 7 s each); the assertions are on the
recording and on the findings ``drive_rig.analysis._im_protection`` computes from it.
"""

import math

import numpy as np
import pytest

from drive_core.machines import load_machine_with_overrides, rated_current_amplitude
from drive_rig.bagio import read_bag
from drive_rig.experiment import run_experiment

pytestmark = pytest.mark.integration

RPM = 2 * math.pi / 60
TARGET = 1000 * RPM
T_LOAD = 0.1
T_AT_TARGET = 0.5            # the reference reaches the target


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    base = tmp_path_factory.mktemp("im_protection")
    for meter in (True, False):
        res = run_experiment("im_protection", {"energy_meter": meter}, mode="composed",
                             out=base / f"meter_{meter}", plot=False, progress=False)
        out[meter] = (res, read_bag(res.bag))
    return out


def _vector(cur):
    return np.sqrt((2.0 / 3.0) * (cur.x ** 2 + cur.y ** 2 + cur.z ** 2))


def _i_rated():
    return rated_current_amplitude(load_machine_with_overrides("aeg_eam90sy4", ""))


def test_plain_limiter_never_reaches_the_target(runs):
    res, rec = runs[False]
    pr = res.findings["metrics"]["im_protection"]
    shaft, lim = rec.topic("shaft"), rec.topic("protection_limits")
    I_r = _i_rated()
    assert np.allclose(lim.x, I_r, rtol=0, atol=1e-9)          # the limit never leaves rated
    assert not pr["target_reached_after_load"]
    after = shaft.t > T_LOAD
    assert np.max(shaft.velocity[after]) < 0.95 * TARGET
    assert pr["speed_max_after_load"] < 0.95 * TARGET
    # settled where the limited torque balances the bank, well below the target
    assert pr["speed_end"] == pytest.approx(np.mean(shaft.velocity[shaft.t > 2.0]), rel=1e-3)
    assert pr["speed_end"] < 0.9 * TARGET


def test_energy_meter_reaches_the_target_then_falls_back_after_the_trip(runs):
    res, rec = runs[True]
    pr = res.findings["metrics"]["im_protection"]
    shaft, lim, cur = rec.topic("shaft"), rec.topic("protection_limits"), rec.topic("phase_currents")
    I_r = _i_rated()
    # the transient limit lets the current vector above rated, and the target is reached
    assert pr["target_reached_after_load"]
    assert np.max(shaft.velocity[shaft.t > T_AT_TARGET]) >= 0.98 * TARGET
    i = _vector(cur)
    assert np.mean(i[(cur.t > 0.8) & (cur.t < 1.5)]) > 1.2 * I_r
    # the meter trips (limit drops to the rated amplitude) after the target was reached ...
    t_trip = pr["t_trip"]
    assert t_trip is not None and pr["t_reached"] < t_trip
    # held at rated current after the trip, the meter stays at its threshold (noise only)
    assert lim.z[lim.t < t_trip - 1e-3].max() < 1.0 and lim.z[lim.t >= t_trip].min() > 0.99
    assert np.allclose(lim.x[lim.t >= t_trip], I_r, rtol=0, atol=1e-9)
    assert np.mean(shaft.velocity[(shaft.t > t_trip - 0.3) & (shaft.t < t_trip)]) >= 0.98 * TARGET
    # ... and the speed falls back below 95 %, to the plain limiter's balance (seed: "reaching
    # the same steady-state value as in the previous case")
    late = shaft.t > t_trip + 0.3
    assert np.all(shaft.velocity[late] < 0.95 * TARGET)
    assert pr["speed_end"] == pytest.approx(runs[False][0].findings["metrics"]["im_protection"]["speed_end"],
                                            rel=0.01)


def test_current_vector_held_at_rated_after_the_trip(runs):
    res, rec = runs[True]
    t_trip = res.findings["metrics"]["im_protection"]["t_trip"]
    cur = rec.topic("phase_currents")
    i = _vector(cur)
    assert np.max(i[cur.t > t_trip + 0.3]) <= 1.02 * _i_rated()
