"""Energy-meter overcurrent protection (seed 000 section IV) and the protection supervisor."""

from __future__ import annotations

import dataclasses
import math

import pytest

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine
from drive_protection.energy_meter import EnergyMeter, MeterState
from drive_protection.supervisor import ERROR, OK, WARN, Supervisor, SupervisorConfig

DT = 1e-4
I_R = 2.87
I_TR = 2 * I_R
E_THR = (I_TR ** 2 - I_R ** 2) * 0.5   # = 1.5 I_r^2 A^2 s: 0.5 s at the transient limit


def _meter(**kw):
    return EnergyMeter(I_R, E_THR, I_TR, **kw)


def _run(meter, segments):
    """Feed (duration [s], current [A]) segments; return the first trip time and the states."""
    t, t_trip, states = 0.0, None, []
    for duration, i in segments:
        for _ in range(int(round(duration / DT))):
            s = meter.step(DT, i)
            t += DT
            states.append((t, s))
            if s.tripped and t_trip is None:
                t_trip = t
    return t_trip, states


# ---------------------------------------------------------------------------- energy meter


def test_sustained_overload_trips_at_the_predicted_time():
    m = _meter()
    i = 1.5 * I_R
    # E_threshold / (i^2 - I_r^2) = 1.5 I_r^2 / (1.25 I_r^2) = 1.2 s, whatever I_r
    assert m.trip_time(i) == pytest.approx(1.2, rel=1e-12)
    t_trip, states = _run(m, [(1.5, i)])
    assert t_trip == pytest.approx(1.2, abs=1.5 * DT)
    before = [s for t, s in states if t < 1.2 - 2 * DT]
    assert all(not s.tripped and s.i_limit == I_TR for s in before)
    after = [s for t, s in states if t > 1.2 + 2 * DT]
    assert all(s.tripped and s.i_limit == I_R for s in after)
    # at the transient limit itself: 0.5 s (the supervisor's default definition)
    t_trip, _ = _run(_meter(), [(1.0, I_TR)])
    assert t_trip == pytest.approx(0.5, abs=1.5 * DT)
    # the sign of the current does not matter; rated current never trips
    t_trip, _ = _run(_meter(), [(1.5, -i)])
    assert t_trip == pytest.approx(1.2, abs=1.5 * DT)
    assert _run(_meter(), [(5.0, I_R)])[0] is None
    assert m.trip_time(I_R) == math.inf


def test_single_short_overload_does_not_trip_and_discharges():
    m = _meter()
    # 0.3 s at 2 I_r stores 0.3 * 3 I_r^2 = 0.9 I_r^2 < 1.5 I_r^2
    t_trip, states = _run(m, [(0.3, I_TR)])
    assert t_trip is None
    assert m.E == pytest.approx(0.9 * I_R ** 2, rel=1e-6)
    assert m.fraction == pytest.approx(0.6, rel=1e-6)
    # at zero current it discharges at I_r^2: empty after 0.9 s, then stays at 0
    _run(m, [(0.85, 0.0)])
    assert m.E == pytest.approx(0.05 * I_R ** 2, rel=1e-3)
    _run(m, [(0.1, 0.0)])
    assert m.E == 0.0


def test_repeated_short_overloads_trip_although_each_is_below_threshold():
    # cycle: 0.3 s at 2 I_r (+0.9 I_r^2), 0.2 s at 0 A (-0.2 I_r^2): +0.7 I_r^2 per cycle;
    # the second overload reaches 1.5 I_r^2 after (1.5 - 0.7)/3 = 0.2667 s: t = 0.7667 s
    cycle = [(0.3, I_TR), (0.2, 0.0)]
    t_trip, _ = _run(_meter(), cycle * 4)
    assert t_trip == pytest.approx(0.5 + 0.8 / 3.0, abs=2 * DT)
    # the same overloads with rests long enough to discharge (>= 0.9 s) never trip
    assert _run(_meter(), [(0.3, I_TR), (1.0, 0.0)] * 4)[0] is None
    # a meter reset between the overloads (what the seed warns against) would not trip either
    m = _meter()
    for _ in range(4):
        assert _run(m, cycle)[0] is None
        m.reset()


def test_release_only_after_discharge():
    m = _meter()
    t_trip, _ = _run(m, [(0.6, I_TR)])
    assert t_trip == pytest.approx(0.5, abs=1.5 * DT)
    assert m.E == pytest.approx(E_THR)       # clamped at E_max = E_threshold
    # limited to I_r the meter holds: the protection stays active
    _run(m, [(1.0, I_R)])
    assert m.tripped and m.i_limit == I_R
    # at 0.5 I_r it discharges at 0.75 I_r^2: 1.5/0.75 = 2 s to empty
    t_half = None
    t, released_at = 0.0, None
    for _ in range(int(2.5 / DT)):
        s = m.step(DT, 0.5 * I_R)
        t += DT
        if t_half is None and s.E < 0.5 * E_THR:
            t_half = t
            assert s.tripped and s.i_limit == I_R   # hysteresis: not released at half
        if not s.tripped and released_at is None:
            released_at = t
            assert s.i_limit == I_TR and s.E == 0.0
    assert released_at == pytest.approx(2.0, abs=1.5 * DT)


def test_release_level_and_e_max():
    m = _meter(E_max=2 * E_THR, release=0.5 * E_THR)
    _run(m, [(2.0, I_TR)])
    assert m.E == pytest.approx(2 * E_THR)
    # from 2 E_thr down to 0.5 E_thr at zero current: 1.5 * 1.5 I_r^2 / I_r^2 = 2.25 s
    t, released_at = 0.0, None
    for _ in range(int(3.0 / DT)):
        s = m.step(DT, 0.0)
        t += DT
        if not s.tripped and released_at is None:
            released_at = t
    assert released_at == pytest.approx(2.25, abs=1.5 * DT)


def test_meter_errors():
    with pytest.raises(ParameterError, match="i_transient"):
        EnergyMeter(I_R, E_THR, 0.5 * I_R)
    with pytest.raises(ParameterError, match="E_max"):
        EnergyMeter(I_R, E_THR, I_TR, E_max=0.5 * E_THR)
    with pytest.raises(ParameterError, match="release"):
        EnergyMeter(I_R, E_THR, I_TR, release=E_THR)
    with pytest.raises(ParameterError, match="I_rated"):
        EnergyMeter(-1.0, E_THR, I_TR)
    m = _meter()
    with pytest.raises(InputError, match="input i"):
        m.step(DT, math.nan)
    with pytest.raises(InputError, match="dt"):
        m.step(0.0, 1.0)
    assert m.E == 0.0
    assert isinstance(m.step(DT, 0.0), MeterState)


# ---------------------------------------------------------------------------- supervisor


@pytest.fixture(scope="module")
def spec():
    return load_machine("festo_emms_as_70")


def test_config_defaults_from_rated_values(spec):
    c = SupervisorConfig.from_machine(spec)
    assert c.I_rated == 2.870
    assert c.i_transient == pytest.approx(5.74)
    assert c.omega_max == pytest.approx(1.2 * 429.351)
    assert c.E_threshold == pytest.approx((5.74 ** 2 - 2.87 ** 2) * 0.5)  # 12.356 A^2 s
    assert c.watchdog_timeout == 0.5
    c2 = SupervisorConfig.from_machine(spec, omega_max=300.0, watchdog_timeout=1.0)
    assert c2.omega_max == 300.0 and c2.watchdog_timeout == 1.0
    # a plain limiter (never above rated): the threshold falls back to I_r^2 * 0.5 s
    c3 = SupervisorConfig.from_machine(spec, i_transient=spec.rated.I)
    assert c3.E_threshold == pytest.approx(2.87 ** 2 * 0.5)
    with pytest.raises(ParameterError, match="omega_mx"):
        SupervisorConfig.from_machine(spec, omega_mx=1.0)
    no_rated = dataclasses.replace(spec, rated=dataclasses.replace(spec.rated, I=None))
    with pytest.raises(ParameterError, match="rated.I"):
        SupervisorConfig.from_machine(no_rated)
    with pytest.raises(ParameterError, match="i_transient"):
        SupervisorConfig.from_machine(spec, i_transient=1.0)


def _sup(spec, **kw):
    return Supervisor(SupervisorConfig.from_machine(spec, **kw))


def _step(s, t, i=1.0, w=100.0, v=50.0, seen=None, now=None):
    return s.step(t, DT, i, w, v, {} if seen is None else seen, t if now is None else now)


def test_nominal_and_energy_meter_levels(spec):
    s = _sup(spec)
    out = _step(s, 0.0)
    assert (out.level, out.enable, out.tripped_by, out.message) == (OK, True, None, "ok")
    assert out.i_limit == pytest.approx(5.74)
    # sustained overload at the transient limit: WARN from half the threshold (0.25 s),
    # meter trip at 0.5 s -> limit to rated, drive still enabled
    t, levels, t_warn, t_trip = 0.0, set(), None, None
    for k in range(int(0.6 / DT)):
        t = (k + 1) * DT
        out = _step(s, t, i=-5.74)  # magnitude counts
        levels.add(out.level)
        if out.level == WARN and t_warn is None:
            t_warn = t
        if out.tripped_by == "energy_meter" and t_trip is None:
            t_trip = t
    assert t_warn == pytest.approx(0.25, abs=2 * DT)
    assert t_trip == pytest.approx(0.5, abs=2 * DT)
    assert levels == {OK, WARN}
    assert out.enable and out.i_limit == pytest.approx(2.87) and out.meter_fraction == pytest.approx(1.0)
    assert "limited to rated" in out.message


def test_overspeed_trip_latches(spec):
    s = _sup(spec)
    assert _step(s, 0.0, w=515.0).level == OK      # 1.2 * 429.35 = 515.2 rad/s
    out = _step(s, DT, w=-520.0)
    assert (out.level, out.enable, out.tripped_by, out.i_limit) == (ERROR, False, "overspeed", 0.0)
    assert "overspeed" in out.message and "515.2" in out.message
    again = _step(s, 2 * DT, w=0.0)
    assert (again.level, again.enable, again.message) == (ERROR, False, out.message)
    s.reset()
    assert _step(s, 3 * DT).level == OK


@pytest.mark.parametrize("signal, kwargs, topic", [
    ("i_a", {"i": math.nan}, "phase_currents"),
    ("omega_m", {"w": math.inf}, "shaft"),
    ("v_cmd", {"v": math.nan}, "voltage_command"),
])
def test_non_finite_input_trips_naming_the_signal(spec, signal, kwargs, topic):
    s = _sup(spec)
    _step(s, 0.0)
    out = _step(s, DT, **kwargs)
    assert (out.level, out.enable, out.tripped_by) == (ERROR, False, f"nan:{signal}")
    assert signal in out.message and topic in out.message
    assert not _step(s, 2 * DT).enable   # latched
    # v_cmd = None means "no command to check", not a fault
    s.reset()
    assert s.step(0.0, DT, 1.0, 1.0, None, {}, 0.0).level == OK


def test_watchdog_names_the_silent_input(spec):
    s = _sup(spec)  # timeout 0.5 s
    seen = {"voltage_command": 10.0, "phase_currents": 10.5}
    assert _step(s, 0.1, seen=seen, now=10.45).level == OK
    out = _step(s, 0.1, seen=seen, now=10.52)
    assert (out.level, out.enable, out.tripped_by) == (ERROR, False, "watchdog:voltage_command")
    assert out.message.startswith("controller silent: no voltage_command for 0.52 s")
    # latched even when the command comes back
    out2 = _step(s, 0.2, seen={"voltage_command": 10.6, "phase_currents": 10.6}, now=10.6)
    assert not out2.enable and out2.message == out.message
    # never seen (None): the silence counts from the supervisor's first call
    s = _sup(spec, watchdog_timeout=0.2)
    assert _step(s, 0.0, seen={"shaft": None}, now=100.0).level == OK
    out = _step(s, 0.0, seen={"shaft": None}, now=100.3)
    assert out.message.startswith("plant silent: no shaft for 0.30 s")
    # an unknown input name is named as itself
    s = _sup(spec)
    out = _step(s, 0.0, seen={"gizmo": 0.0}, now=1.0)
    assert out.tripped_by == "watchdog:gizmo" and out.message.startswith("gizmo silent")


def test_dt_zero_rechecks_without_moving_the_meter(spec):
    s = _sup(spec)
    for k in range(1000):
        _step(s, k * DT, i=5.74)
    E = s.meter.E
    out = s.step(0.1, 0.0, 5.74, 100.0, None, {"voltage_command": 0.0}, 0.3)
    assert s.meter.E == E and out.enable
    out = s.step(0.1, 0.0, 5.74, 100.0, None, {"voltage_command": 0.0}, 0.6)
    assert out.tripped_by == "watchdog:voltage_command"


def test_supervisor_caller_errors(spec):
    s = _sup(spec)
    with pytest.raises(InputError, match="now"):
        s.step(0.0, DT, 1.0, 1.0, 1.0, {}, math.nan)
    with pytest.raises(InputError, match="dt"):
        s.step(0.0, -DT, 1.0, 1.0, 1.0, {}, 0.0)
    with pytest.raises(InputError, match="last_seen"):
        s.step(0.0, DT, 1.0, 1.0, 1.0, {"voltage_command": math.nan}, 0.0)
