"""Every named experiment, composed run, its finding asserted from the recording.

One test per experiment (docs/experiments.md gives the numbers): the scenario runs composed
(the same stages and samples as the ROS graph, see test_graph.py), the bag is read back
and the assertions are on the recorded signals and on ``findings["metrics"]``, which
``drive_rig.analysis`` computes from the bag. Expected values come from physics or the
seed, never from the run itself. The whole file takes about 13 s (about 30 s on a busy machine).
"""

import math

import numpy as np
import pytest

from drive_rig import scenarios
from drive_rig.bagio import read_bag
from drive_rig.experiment import run_experiment
from drive_rig.metrics import step_metrics

pytestmark = pytest.mark.integration

_RUNS = {}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """run(name, **params) -> (result, recording), each experiment run once per module."""

    def _run(name, **params):
        key = (name, tuple(sorted(params.items())))
        if key not in _RUNS:
            label = "_".join([name] + [f"{k}-{v}" for k, v in sorted(params.items())])
            out = tmp_path_factory.mktemp("exp") / label
            result = run_experiment(name, params or None, mode="composed", out=out,
                                    plot=False, progress=False)
            _RUNS[key] = (result, read_bag(out))
        return _RUNS[key]

    yield _run
    _RUNS.clear()


def _mean(topic, field, t0, t1=math.inf):
    sel = (topic.t >= t0) & (topic.t < t1)
    assert sel.any(), f"no samples of {topic.name} in [{t0}, {t1})"
    return float(np.mean(topic[field][sel]))


def _noise_band(rec) -> float:
    """What the current sensor itself adds [A]: 6 sigma of its noise plus one ADC step."""
    s = rec.description["machine"]["sensors"]
    return 6.0 * s["current_noise"] + 2.0 * s["adc_range"] / 2 ** s["adc_bits"]


def _supervisor_config(name, **params):
    sc = scenarios.make(name, **params)
    node = sc.nodes["supervisor"]
    return node.stage_class()(node.config).core_config


def _meter_from_current(t, i, I_r, E_th, dt):
    """The seed-000 meter recomputed from the recorded current: E_{k+1} = clip(E_k + (i_k^2 - I_r^2) dt)."""
    E, out = 0.0, np.empty(len(i))
    for k, ik in enumerate(i):
        E = min(max(E + (ik * ik - I_r * I_r) * dt, 0.0), E_th)
        out[k] = E
    return out


# -- cascaded speed control -------------------------------------------------------------

def test_speed_step_reaches_the_reference_within_the_current_limit(run):
    result, rec = run("speed_step")
    m = result.findings["metrics"]["step"]
    assert m["final_value"] == pytest.approx(200.0, rel=0.005)
    assert m["settled"] and m["settling_time"] < 0.05
    assert m["rise_time"] < 0.015
    assert m["overshoot_percent"] < 15.0          # plain PI: e^-2 = 13.5 %; 2-DOF PI: ~0
    # the controller never asks for, and the plant never carries, more than the transient limit
    cur, lim = rec.topic("phase_currents"), rec.topic("protection_limits")
    assert np.max(np.abs(cur.x)) <= np.max(lim.x) + _noise_band(rec)


def test_speed_ramp_is_tracked(run):
    result, rec = run("speed_ramp")
    tr = result.findings["metrics"]["tracking"]
    # 300 rad/s in 0.2 s = 1500 rad/s^2; a reference response omega_s/(s + omega_s) with the
    # speed loop's 2 pi 30 rad/s lags by a/omega_s = 8.0 rad/s, a plain PI (type-2 loop)
    # tracks the ramp with no steady error: 10 rad/s rms (3.3 % of the final speed) bounds both
    assert tr["rms"] < 10.0
    assert tr["peak"] < 15.0
    shaft = rec.topic("shaft")
    assert _mean(shaft, "velocity", 0.3) == pytest.approx(300.0, rel=0.005)


def test_load_step_observer_converges_to_the_load_and_speed_recovers(run):
    result, rec = run("load_step")
    m = result.findings["metrics"]["load_step"]
    load, speed, t_load = 1.5, 200.0, 0.15
    # the observer models viscous and Coulomb friction with the nominal parameters, which
    # here are the plant's own: it sees no unmodelled friction, so its estimate must be the
    # external load alone (without its friction model it would read B*200 + T_c = 1.02 N m
    # before the step and 2.52 N m after)
    desc = rec.description
    plant = desc["machine"]["parameters"]
    nominal = scenarios.make("load_step").nodes["load_torque_observer"].config
    assert nominal["machine"] == desc["nodes"]["plant"]["parameters"]["machine"]
    assert not nominal["machine_overrides"]
    assert m["estimate_before"] == pytest.approx(0.0, abs=0.05 * load)
    assert m["estimate_after"] == pytest.approx(load, rel=0.05)
    # the same number from the recorded current and speed (torque balance at steady state)
    cur, shaft = rec.topic("phase_currents"), rec.topic("shaft")
    t_end = shaft.t[-1]
    i_ss, w_ss = _mean(cur, "x", t_end - 0.05), _mean(shaft, "velocity", t_end - 0.05)
    balance = plant["Kt"] * i_ss - plant["B"] * w_ss - plant["T_coulomb"]
    assert balance == pytest.approx(load, rel=0.05)
    assert m["estimate_after"] == pytest.approx(balance, rel=0.05)
    # the speed dips and comes back within 2 %
    assert 0.05 * speed < m["dip"] < 0.5 * speed
    assert math.isfinite(m["recovery_time"]) and m["recovery_time"] < 0.1
    assert w_ss == pytest.approx(speed, rel=0.02)
    assert np.all(np.abs(shaft.velocity[shaft.t > t_load + m["recovery_time"] + 1e-9] - speed) < 0.02 * speed)


# -- seed 002 ---------------------------------------------------------------------------

def _eq3_step(p, volts):
    """Seed 002 eq. (3) step response, computed here with scipy (not the rig's metrics code)."""
    from scipy import signal

    den = [p["J"] * p["L"], p["J"] * p["R"] + p["B"] * p["L"], p["B"] * p["R"] + p["Ke"] * p["Kt"]]
    t = np.linspace(0.0, 0.1, 100001)
    _, y = signal.step(signal.lti([p["Kt"] * volts], den), T=t)
    return t, y, p["Kt"] * volts / den[2]


def test_seed_open_loop_step_follows_eq3_not_the_seeds_table2(run):
    result, rec = run("seed_open_loop_step")
    m = result.findings["metrics"]["step"]
    p = rec.description["machine"]["parameters"]
    assert (p["Kt"], p["Ke"], p["B"]) == (0.864, 0.4986, 0.00533)     # the seed's literal Table 1
    t, y, dc = _eq3_step(p, 360.0)
    pred = step_metrics(t, y, t_step=0.0, initial=0.0, final=dc)
    assert dc == pytest.approx(666.67, rel=1e-4)
    assert m["final_value"] == pytest.approx(dc, rel=0.002)
    assert m["rise_time"] == pytest.approx(pred.rise_time, rel=0.05)
    assert m["settling_time"] == pytest.approx(pred.settling_time, rel=0.05)
    assert m["overshoot_percent"] == pytest.approx(pred.overshoot_percent, rel=0.05)
    # Table 2, open loop: rise ~0.09 s, settling ~0.25 s, overshoot "not significant"
    assert 0.09 > 10 * m["rise_time"]
    assert 0.25 > 10 * m["settling_time"]
    assert m["overshoot_percent"] > 15.0
    # ... back EMF ~214.6 V and 2.6 A at no load: the recording has Ke * 666.7 = 332 V, 4.11 A
    cur, v = rec.topic("phase_currents"), rec.topic("phase_voltages")
    i_ss, v_ss = _mean(cur, "x", 0.2), _mean(v, "x", 0.2)
    e_b = v_ss - p["R"] * i_ss
    assert e_b == pytest.approx(p["Ke"] * dc, rel=0.005)
    assert i_ss == pytest.approx(p["B"] * dc / p["Kt"], rel=0.01)
    assert abs(e_b - 214.6) > 0.4 * 214.6
    assert abs(i_ss - 2.6) > 0.4 * 2.6


def test_seed_closed_loop_step_meets_the_claim_and_regulates_to_4100_rpm(run):
    result, rec = run("seed_closed_loop_step")
    m = result.findings["metrics"]["step"]
    omega_0 = 4100 * 2 * math.pi / 60
    assert m["final_value"] == pytest.approx(omega_0, rel=0.005)
    assert 0.015 <= m["rise_time"] <= 0.030          # claim ~0.025 s
    assert m["overshoot_percent"] < 8.0              # claim ~5 %
    assert m["settled"] and m["settling_time"] < 0.075  # claim ~0.05 s
    # regulated at 4100 r/min, the seed's 214.6 V and 2.6 A are what the model gives
    p = rec.description["machine"]["parameters"]
    cur, v = rec.topic("phase_currents"), rec.topic("phase_voltages")
    i_ss, v_ss = _mean(cur, "x", 0.2), _mean(v, "x", 0.2)
    assert v_ss - p["R"] * i_ss == pytest.approx(214.6, rel=0.01)
    assert i_ss == pytest.approx(2.6, rel=0.03)


# -- protection (seed 000) --------------------------------------------------------------

# the overload runs stop at 1 s: the meter trips at ~0.64 s and the speed has fallen back by ~0.65 s
OVERLOAD = {"duration": 1.0}


def _bank_balance_speed(rec, load, speed, current):
    """Speed where Kt * current balances the resistor-bank load (load/speed) * w plus friction."""
    p = rec.description["machine"]["parameters"]
    return (p["Kt"] * current - p["T_coulomb"]) / (load / speed + p["B"])


def test_overload_energy_meter_allows_overcurrent_then_trips_on_its_i2t(run):
    # the default load: a dynamo on a resistor bank taking 3 N m at 300 rad/s, which needs
    # (3 + B 300 + T_c) / Kt = 5.6 A, between I_r and the transient limit 2 I_r
    result, rec = run("overload", **OVERLOAD)
    pr = result.findings["metrics"]["protection"]
    cfg = _supervisor_config("overload")
    cur, lim, shaft = rec.topic("phase_currents"), rec.topic("protection_limits"), rec.topic("shaft")
    assert "t_trip" in pr and pr["target_reached_after_load"]
    assert 1.5 * cfg.I_rated < pr["i_peak"] <= cfg.i_transient + _noise_band(rec)
    assert _mean(shaft, "velocity", 0.2, pr["t_trip"]) == pytest.approx(300.0, rel=0.01)
    # the trip is where the I^2 t of the recorded current reaches the threshold ...
    E = _meter_from_current(cur.t, np.abs(cur.x), cfg.I_rated, cfg.E_threshold, 1e-4)
    t_cross = cur.t[np.argmax(E >= cfg.E_threshold)]
    assert pr["t_trip"] == pytest.approx(t_cross, abs=2e-4)
    assert np.max(np.abs(lim.z - E / cfg.E_threshold)) < 1e-6
    # ... i.e. about E_th / (i^2 - I_r^2) after the overload began, at its sustained current
    i_over = _mean(cur, "x", 0.2, pr["t_trip"])
    assert pr["t_trip"] - 0.1 == pytest.approx(cfg.E_threshold / (i_over ** 2 - cfg.I_rated ** 2), rel=0.05)
    # then the current is held at rated and the speed falls back to where rated torque
    # balances the bank (seed 000 section VI.A)
    assert np.allclose(lim.x[lim.t > pr["t_trip"]], cfg.I_rated, rtol=0, atol=1e-12)
    assert np.max(cur.x[cur.t > pr["t_trip"] + 0.01]) <= cfg.I_rated + _noise_band(rec)
    w_end = _bank_balance_speed(rec, 3.0, 300.0, cfg.I_rated)
    assert w_end == pytest.approx(150.0, rel=0.01)
    assert pr["speed_end"] == pytest.approx(w_end, rel=0.01)


def test_overload_plain_limiter_never_reaches_the_target(run):
    result, rec = run("overload", energy_meter=False, **OVERLOAD)
    pr = result.findings["metrics"]["protection"]
    I_r = pr["i_rated"]
    cur, lim, shaft = rec.topic("phase_currents"), rec.topic("protection_limits"), rec.topic("shaft")
    assert "t_trip" not in pr and pr["meter_max"] < 0.01   # only noise above I_r reaches the meter
    assert np.all(lim.x == I_r)
    assert not pr["target_reached_after_load"]
    assert _mean(shaft, "velocity", 0.2) == pytest.approx(_bank_balance_speed(rec, 3.0, 300.0, I_r), rel=0.01)
    # once the speed loop sits on the limit the current is the rated one plus sensor noise;
    # in the first ms after the bank is switched in the current loop overshoots its (limited)
    # reference by a few % while the speed collapses (back-EMF feed-forward from the
    # lagging encoder speed)
    assert np.max(np.abs(cur.x)) <= 1.05 * I_r
    settled = cur.t > 0.1 + 0.02
    assert np.max(np.abs(cur.x[settled])) <= I_r + _noise_band(rec)
    assert _mean(cur, "x", 0.3) == pytest.approx(I_r, abs=0.01)
    # the energy meter run ends at the same speed once it has tripped (seed 000 Fig. 9)
    meter, rec_m = run("overload", **OVERLOAD)
    assert meter.findings["metrics"]["protection"]["speed_end"] == pytest.approx(
        _mean(shaft, "velocity", shaft.t[-1] - 0.05), abs=1.0)


def test_repeated_overload_trips_although_each_pulse_is_below_the_threshold(run):
    result, rec = run("repeated_overload", duration=1.2)   # trips in the third pulse, ~0.98 s
    pr = result.findings["metrics"]["protection"]
    cfg = _supervisor_config("repeated_overload")
    assert "t_trip" in pr
    cur = rec.topic("phase_currents")
    t0, period, width = 0.1, 0.4, 0.25
    i2t = []
    for n in range(8):
        a, b = t0 + n * period, t0 + n * period + width
        if b > pr["t_trip"]:
            break
        sel = (cur.t >= a) & (cur.t < b)
        i2t.append(float(np.sum(cur.x[sel] ** 2 - cfg.I_rated ** 2) * 1e-4))
    assert len(i2t) >= 2                                  # at least two whole pulses before the trip
    for e in i2t:
        assert 0.3 * cfg.E_threshold < e < 0.6 * cfg.E_threshold   # ~0.5: alone, no pulse trips
    assert sum(i2t) < cfg.E_threshold < sum(i2t) + 0.6 * cfg.E_threshold
    # the rests between pulses do not empty the meter: it accumulates
    lim = rec.topic("protection_limits")
    rest = (lim.t > t0 + width + 0.01) & (lim.t < t0 + period)
    assert np.min(lim.z[rest]) > 0.4
    n_trip = int((pr["t_trip"] - t0) // period)
    assert n_trip == len(i2t) and (pr["t_trip"] - t0) % period < width
