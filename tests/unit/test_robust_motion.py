"""Robust acceleration control with disturbance feedback (seed 001, Figs. 9-19 to 9-21)
on the rig's DC plant core: load-step rejection with and without the DOB feedback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drive_control.dc_cascade import make_controller
from drive_control.robust_motion import RobustAccelerationController, make_motion_controller
from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine, load_machine_with_overrides
from drive_plant.dc_plant import DCDrivePlant

DT = 1e-4
SPEC = load_machine("festo_emms_as_70")
P = SPEC.parameters
I_MAX = 2 * SPEC.rated.I
T_LOAD, LOAD, SPEED = 0.15, 1.5, 200.0


def load_step(ctrl, spec=SPEC, duration=0.35):
    """The load_step experiment on the plant core: ramp to 200 rad/s, 1.5 N m at 0.15 s.
    Returns (speed before the step, dip below it, final speed)."""
    plant = DCDrivePlant(spec, DT)
    n = int(round(duration / DT))
    w = np.empty(n)
    t = np.arange(n) * DT
    for k in range(n):
        m = plant.measure()
        ref = SPEED * min(t[k] / 0.05, 1.0)
        out = ctrl.step_values(ref, m.omega_m, m.i_a, I_MAX, spec.converter.V_dc)
        plant.step(out.v_ref, LOAD if t[k] >= T_LOAD else 0.0)
        w[k] = plant.truth().omega_m
    before = float(w[(t > T_LOAD - 0.01) & (t < T_LOAD)].mean())
    return before, before - float(w[t >= T_LOAD].min()), float(w[-1])


def test_dob_feedback_makes_the_load_dip_several_times_smaller():
    with_dob = load_step(RobustAccelerationController(P, DT))
    without = load_step(RobustAccelerationController(P, DT, dob_feedback=False))
    cascade = load_step(make_controller("cascade", SPEC, DT))
    # with the DOB: no steady-state error with a P speed controller (infinite stiffness)
    assert abs(with_dob[0] - SPEED) < 0.5 and abs(with_dob[2] - SPEED) < 1.0
    # dip ~ dT / (J_n (g + K_v)) = 1.5 / (6.9e-5 * (1257 + 188)) = 15 rad/s
    assert 10.0 < with_dob[1] < 22.0
    # the same P loop without the feedback: stiffness J K_v only, a permanent droop
    assert without[1] > 4.0 * with_dob[1]
    assert without[2] < SPEED - 100.0
    # and the rig's PI cascade of the same speed bandwidth dips 2.5x as much
    assert cascade[1] > 2.5 * with_dob[1]


def test_dob_makes_the_loop_insensitive_to_a_wrong_inertia():
    """Plant inertia 3 J_n: the DOB lumps (J - J_n) s omega into T_dis (eq. (9.38)); the
    load dip stays close to the nominal one, without the DOB the loop is 3x slower."""
    heavy = load_machine_with_overrides("festo_emms_as_70", {"parameters": {"J": 3 * P.J}})
    nominal = load_step(RobustAccelerationController(P, DT))
    detuned = load_step(RobustAccelerationController(P, DT), spec=heavy)
    assert abs(detuned[2] - SPEED) < 1.0
    assert detuned[1] < 1.3 * nominal[1]


def test_settings_and_inputs_are_checked():
    with pytest.raises(ParameterError, match="dob_current"):
        RobustAccelerationController(P, DT, dob_current="both")
    with pytest.raises(ParameterError, match="unknown setting"):
        make_motion_controller("dob", P, DT, gain=1.0)
    with pytest.raises(ParameterError, match="kind"):
        make_motion_controller("lqr", P, DT)
    c = make_motion_controller("dob", SPEC, DT, g=500.0)
    assert c.describe()["g"] == 500.0
    with pytest.raises(InputError, match="omega_m"):
        c.step_values(1.0, math.inf, 0.0, 5.0, 400.0)
