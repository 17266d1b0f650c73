"""Instantaneous speed observer, seed 001 eqs. (9.41)-(9.47) / Fig. 9-22, on the DC plant core:
a low-resolution encoder read every T1, the observer every T2."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_control.dc_cascade import make_controller
from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine_with_overrides
from drive_estimators.instantaneous_speed_observer import (InstantaneousSpeedObserver, count_speed,
                                                           observer_gains)
from drive_plant.dc_plant import DCDrivePlant
from drive_rig.motion_analysis import iso_core_run

T2 = 1e-4
CPR = 1024                                   # a low-resolution encoder: 61 rad/s per count in T2
SPEC = load_machine_with_overrides("festo_emms_as_70", {"sensors": {"encoder_cpr": CPR}})
P = SPEC.parameters
Q = 2 * math.pi / CPR


@pytest.mark.parametrize("pole", [0.0, 0.3, 0.6, 0.9])
def test_gains_place_a_double_pole(pole):
    """Section-to-section error map of (9.44)-(9.47) measured on the exact model: its
    eigenvalues are the requested double pole (dead-beat at 0)."""
    K = 20
    cols = []
    for e0 in ([1.0, 0.0], [0.0, 1.0]):
        obs = InstantaneousSpeedObserver(P.J, P.Kt, T2, K, pole)
        T1 = obs.T1
        # truth: constant speed 100 rad/s, zero current, zero disturbance, exact angle
        obs.reset(omega=100.0 + e0[0], T_dis=e0[1] * P.J / T1)
        th = 0.0
        for k in range(K + 1):
            obs.step(0.0, th)
            th += 100.0 * T2
        cols.append([obs.omega - 100.0, obs.T_dis * T1 / P.J])
    A = np.array(cols).T
    np.testing.assert_allclose(np.linalg.eigvals(A), [pole, pole], atol=2e-4)
    g1, g2 = observer_gains(pole)
    assert 0.0 < g1 <= 1.0 and 0.0 < g2 <= 1.0


def _run(K, duration=0.5):
    """Open-loop 150 V with a 1 N m load at 0.3 s (drive_rig.motion_analysis.iso_core_run):
    rms errors against the true speed after 0.1 s of the observer, of counting over T2 and
    of counting over T1 (held)."""
    r = iso_core_run(K=K, cpr=CPR, duration=duration, dt=T2)
    s = r["t"] > 0.1
    rms = lambda key: float(np.sqrt(np.mean(np.square(r[key][s] - r["omega"][s]))))  # noqa: E731
    return rms("omega_hat"), rms("count_T2"), rms("count_T1")


def test_speed_resolution_beats_counting_at_the_same_sampling():
    """T2 = 100 us, T1 = 1 ms (K = 10), 1024 counts/rev: counting over T2 resolves only
    61 rad/s; the observer gives the speed every T2 with an error of ~1 rad/s rms."""
    obs, t2, t1 = _run(K=10)
    assert t2 > 15.0                    # plain counting at T2: quantisation noise
    assert obs < t2 / 10.0
    assert obs < t1                     # and better than the T1-old held count


def test_speed_observer_in_the_loop_is_stable_where_the_held_count_is_not():
    """Speed loop at 2 pi 30 rad/s with T1 = 5 ms (K = 50, Fig. 9-24): fed with the speed
    counted over T1 (held 5 ms, 2.5 ms old on average) the loop rings; fed with the
    observer's speed every T2 it is well damped."""
    K = 50

    def loop(source):
        plant = DCDrivePlant(SPEC, T2)
        ctrl = make_controller("cascade", SPEC, T2)
        obs = InstantaneousSpeedObserver(P.J, P.Kt, T2, K, 0.6, Q, B_n=P.B)
        th_T1, held, w, i_prev = None, 0.0, [], 0.0
        for k in range(int(0.4 / T2)):
            m = plant.measure()
            w_obs = obs.step(i_prev, m.theta_m)
            if k % K == 0:
                if th_T1 is not None:
                    held = count_speed(m.theta_m, th_T1, K * T2)
                th_T1 = m.theta_m
            fb = w_obs if source == "observer" else held
            out = ctrl.step_values(100.0 if k * T2 >= 0.05 else 0.0, fb, m.i_a, 5.74, 400.0)
            i_prev = out.i_ref
            plant.step(out.v_ref, 0.0)
            w.append(plant.truth().omega_m)
        w = np.array(w)
        return float(w.max()), float(np.ptp(w[int(0.3 / T2):]))

    peak_obs, ripple_obs = loop("observer")
    peak_cnt, ripple_cnt = loop("count")
    assert peak_obs < 105.0 and ripple_obs < 2.0
    assert ripple_cnt > 20 * ripple_obs      # measured: 393 vs 0.57 rad/s peak to peak


def test_errors_are_named():
    with pytest.raises(ParameterError, match="pole"):
        InstantaneousSpeedObserver(P.J, P.Kt, T2, 10, pole=1.0)
    with pytest.raises(ParameterError, match="K"):
        InstantaneousSpeedObserver(P.J, P.Kt, T2, 0)
    with pytest.raises(InputError, match="theta_m"):
        InstantaneousSpeedObserver(P.J, P.Kt, T2, 10).step(0.0, math.nan)
