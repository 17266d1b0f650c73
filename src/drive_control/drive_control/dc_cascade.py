"""DC machine controllers: speed/current cascade, the seed's PID speed loop, open loop.

Three controllers share one interface, ``step(inp: ControlInputs) -> ControlOutput`` plus
``reset()``, and :func:`make_controller` selects one by name (``"cascade"``, ``"pid"``,
``"open_loop"``), so a node or the composed runner chooses by configuration.

Machine model (seed 002, eqs. (1)-(2), nominal parameters :class:`DCMachineParams`):

.. math::

    v_a = R i_a + L \\frac{di_a}{dt} + K_e \\omega_m, \\qquad
    J \\frac{d\\omega_m}{dt} = K_t i_a - B \\omega_m - T_{fric} - T_L

Cascade (:class:`DCCascadeController`)
--------------------------------------
Outer speed PI (two degrees of freedom):
:math:`i_{ref} = K_{p,\\omega}(b_\\omega\\omega_{ref} - \\omega_m) + K_{i,\\omega}\\int(\\omega_{ref} - \\omega_m)dt`
limited to :math:`\\pm i_{max}` (the protection's current limit, per step). Inner current PI:
:math:`v_{ref} = \\mathrm{PI}_i(i_{ref} - i_a) + K_e\\,\\omega_m` (back-EMF feed-forward,
optional) limited to :math:`\\pm V_{dc}`. Both PIs use back-calculation anti-windup from the
saturated value (:mod:`drive_control.pi`); in addition the speed integrator is frozen
while the voltage is saturated in the direction the speed error pushes (the current loop
then cannot deliver the requested current, so integrating would only wind up).

One period of it is compiled, :func:`drive_control.control_kernels.cascade_step` (the same
kernel the fused composed run calls).

Gains (:meth:`CascadeGains.design`):

* current loop, pole-zero cancellation (IMC): :math:`K_{p,i} = L\\omega_c`,
  :math:`K_{i,i} = R\\omega_c`. The PI zero :math:`R/L` cancels the armature pole; with the
  back-EMF fed forward the loop is :math:`\\omega_c/s` and the closed current loop is
  :math:`\\omega_c/(s + \\omega_c)`. Default :math:`\\omega_c = 2\\pi\\,300` rad/s (at
  :math:`T_s = 100\\,\\mu s`, :math:`\\omega_c T_s = 0.19`, well inside the discrete range).
* speed loop, pole placement at a bandwidth :math:`\\omega_s` (default :math:`\\omega_c/10`,
  so the current loop is seen as unity): the closed loop
  :math:`J s^2 + (B + K_t K_{p,\\omega}) s + K_t K_{i,\\omega}` gets a critically damped
  double pole at :math:`-\\omega_s`: :math:`K_{p,\\omega} = (2J\\omega_s - B)/K_t`,
  :math:`K_{i,\\omega} = J\\omega_s^2/K_t`. This is preferred to pole-zero cancellation of
  the mechanical pole :math:`B/J` (which would give :math:`K_{i,\\omega} = B\\omega_s/K_t`:
  a very slow integral and load-step recovery in :math:`J/B`) and is equivalent in spirit to
  the symmetric optimum (PI zero at :math:`\\omega_s/2`, phase margin ~76 deg neglecting the
  current loop; ~54 deg with the current loop's lag and the encoder's 0.5 ms).
* reference weight :math:`b_\\omega = K_{i,\\omega}/(K_{p,\\omega}\\omega_s)` (about 1/2):
  the reference sees the zero :math:`-K_{i,\\omega}/(b_\\omega K_{p,\\omega}) = -\\omega_s`,
  which cancels one of the double poles, so a (small, unsaturated) reference step gives a
  first-order response :math:`\\omega_s/(s + \\omega_s)`: no overshoot, rise 10-90 %
  :math:`2.2/\\omega_s` (11.7 ms at the default), instead of the 13.5 % (:math:`e^{-2}`)
  overshoot of the plain PI (``b_w = 1``). The load response keeps the double pole: a
  load step :math:`\\Delta T` gives a dip :math:`\\Delta T/(J\\omega_s e)` at
  :math:`t = 1/\\omega_s`. Large steps are shaped by the current limit.

The seed's PID speed loop (:class:`DCPIDSpeedController`)
---------------------------------------------------------
Seed 002 closes the speed loop with a PID on eq. (3) directly to the armature voltage and
claims rise ~0.025 s, settling ~0.05 s and overshoot ~5 %. See :func:`seed_pid_gains` for
the design and what is reached.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple

from drive_core.errors import InputError, ParameterError
from drive_core.machines import DCMachineParams, MachineSpec

from .control_kernels import cascade_step, open_loop_step, pid_speed_step
from .pi import PI, PID

__all__ = [
    "CascadeGains", "ControlInputs", "ControlOutput", "DCCascadeController",
    "OpenLoopController", "OpenLoopVoltage", "PIDGains", "SeedPIDDesign",
    "DCPIDSpeedController", "seed_pid_gains", "pid_closed_loop_tf", "make_controller", "CONTROLLER_KINDS",
]

_NAN = math.nan


def _number(name: str, value: Any, rule: str = "any") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}: must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name}: must be finite, got {value!r}")
    if rule == ">0" and not value > 0.0:
        raise ParameterError(f"{name}: must be > 0, got {value!r}")
    if rule == ">=0" and value < 0.0:
        raise ParameterError(f"{name}: must be >= 0, got {value!r}")
    return value


def _check_dt(dt: Any) -> float:
    return _number("dt", dt, ">0")


@dataclass(frozen=True)
class CascadeGains:
    """Gains of the DC speed/current cascade.

    Attributes
    ----------
    omega_c : float
        Current-loop bandwidth [rad/s].
    omega_s : float
        Speed-loop bandwidth [rad/s].
    Kp_i : float
        Current PI proportional gain [V/A].
    Ki_i : float
        Current PI integral gain [V/(A s)].
    Kp_w : float
        Speed PI proportional gain [A s/rad].
    Ki_w : float
        Speed PI integral gain [A/rad].
    back_emf_ff : bool
        Add ``Ke_nominal * omega_m`` to the voltage reference.
    b_w : float
        Reference weight of the speed P term, ``Kp_w (b_w omega_ref - omega_m)`` [-]
        (1: plain PI; :meth:`design` sets the value that cancels the PI zero).
    """

    omega_c: float
    omega_s: float
    Kp_i: float
    Ki_i: float
    Kp_w: float
    Ki_w: float
    back_emf_ff: bool = True
    b_w: float = 1.0

    def __post_init__(self):
        for name in ("omega_c", "omega_s"):
            _number(f"CascadeGains.{name}", getattr(self, name), ">0")
        for name in ("Kp_i", "Ki_i", "Kp_w", "Ki_w", "b_w"):
            _number(f"CascadeGains.{name}", getattr(self, name), ">=0")
        if not isinstance(self.back_emf_ff, bool):
            raise ParameterError(f"CascadeGains.back_emf_ff: must be true or false, got {self.back_emf_ff!r}")

    @classmethod
    def design(cls, machine: DCMachineParams, omega_c: float = 2.0 * math.pi * 300.0,
               omega_s: float | None = None, back_emf_ff: bool = True) -> "CascadeGains":
        """Design the cascade from the nominal machine (see the module docstring).

        Parameters
        ----------
        machine : DCMachineParams
            Nominal machine (R [ohm], L [H], Kt [N m/A], J [kg m^2], B [N m s/rad]).
        omega_c : float
            Current-loop bandwidth [rad/s], default 2 pi 300.
        omega_s : float, optional
            Speed-loop bandwidth [rad/s], default ``omega_c / 10``; must be < ``omega_c / 2``.
        back_emf_ff : bool
            Back-EMF feed-forward on (default).

        Returns
        -------
        CascadeGains
        """
        if not isinstance(machine, DCMachineParams):
            raise ParameterError(f"machine: need DCMachineParams, got {type(machine).__name__}")
        omega_c = _number("omega_c", omega_c, ">0")
        omega_s = omega_c / 10.0 if omega_s is None else _number("omega_s", omega_s, ">0")
        if not omega_s < 0.5 * omega_c:
            raise ParameterError(
                f"omega_s: speed bandwidth {omega_s:g} rad/s must be < omega_c/2 = "
                f"{0.5 * omega_c:g} rad/s (the cascade needs a faster inner loop)")
        m = machine
        Kp_w = (2.0 * m.J * omega_s - m.B) / m.Kt
        if not Kp_w > 0.0:
            raise ParameterError(
                f"omega_s: {omega_s:g} rad/s is below the machine's own damping B/(2J) = "
                f"{m.B / (2.0 * m.J):g} rad/s; choose a larger speed bandwidth")
        Ki_w = m.J * omega_s * omega_s / m.Kt
        return cls(omega_c=omega_c, omega_s=omega_s, Kp_i=m.L * omega_c, Ki_i=m.R * omega_c,
                   Kp_w=Kp_w, Ki_w=Ki_w, back_emf_ff=bool(back_emf_ff),
                   b_w=Ki_w / (Kp_w * omega_s))


@dataclass(frozen=True)
class ControlInputs:
    """One period's controller inputs (measurements at ``t_k``, reference, limits).

    Attributes
    ----------
    omega_ref : float
        Speed reference [rad/s].
    omega_m : float
        Measured (encoder) shaft speed [rad/s].
    i_a : float
        Measured armature current [A].
    i_max : float
        Current limit from the protection [A], >= 0 (0 with torque disabled).
    V_dc : float
        DC-link voltage [V], > 0: the voltage reference is limited to +-V_dc.
    v_cmd : float
        Commanded voltage [V], used by the open-loop controller only (NaN otherwise).
    """

    omega_ref: float
    omega_m: float
    i_a: float
    i_max: float
    V_dc: float
    v_cmd: float = _NAN


@dataclass(frozen=True)
class ControlOutput:
    """Controller output for one period.

    Attributes
    ----------
    v_ref : float
        Armature voltage reference [V], within +-V_dc.
    i_ref : float
        Armature current reference [A]; NaN for controllers without a current loop
        (PID speed loop, open loop).
    """

    v_ref: float
    i_ref: float


def _is_finite_number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _check_common(w_ref: float, w: float, i: float, i_max: float, v_dc: float) -> None:
    """Finite measurements/reference, ``0 <= i_max < inf`` and ``0 < V_dc < inf``.

    Raises
    ------
    InputError
        Naming the first offending input.
    """
    try:
        ok = (math.isfinite(w_ref) and math.isfinite(w) and math.isfinite(i)
              and 0.0 <= i_max < math.inf and 0.0 < v_dc < math.inf)
    except TypeError:
        ok = False
    if ok:
        return
    for name, value, unit in (("omega_ref", w_ref, "rad/s"), ("omega_m", w, "rad/s"), ("i_a", i, "A")):
        if not _is_finite_number(value):
            raise InputError(f"controller input {name}: must be a finite number [{unit}], got {value!r}")
    if not (_is_finite_number(i_max) and i_max >= 0.0):
        raise InputError(f"controller input i_max: must be finite and >= 0 [A], got {i_max!r}")
    raise InputError(f"controller input V_dc: must be finite and > 0 [V], got {v_dc!r}")


class DCCascadeController:
    """Cascaded speed/current PI control of the DC machine (see module docstring).

    Parameters
    ----------
    machine : DCMachineParams
        Nominal model (used for the back-EMF feed-forward ``Ke``).
    gains : CascadeGains
        Loop gains, typically :meth:`CascadeGains.design`.
    dt : float
        Control period [s].
    """

    kind = "cascade"

    def __init__(self, machine: DCMachineParams, gains: CascadeGains, dt: float):
        if not isinstance(machine, DCMachineParams):
            raise ParameterError(f"machine: need DCMachineParams, got {type(machine).__name__}")
        if not isinstance(gains, CascadeGains):
            raise ParameterError(f"gains: need CascadeGains, got {type(gains).__name__}")
        self.machine = machine
        self.gains = gains
        self.dt = _check_dt(dt)
        if gains.omega_c * self.dt > 1.0:
            raise ParameterError(
                f"omega_c: current bandwidth {gains.omega_c:g} rad/s too high for dt = "
                f"{self.dt:g} s (need omega_c*dt <= 1)")
        self._Ke_ff = machine.Ke if gains.back_emf_ff else 0.0
        self._b_w = gains.b_w
        self.speed_pi = PI(gains.Kp_w, gains.Ki_w, name="speed PI")
        self.current_pi = PI(gains.Kp_i, gains.Ki_i, name="current PI")
        self.voltage_saturated = False

    def reset(self) -> None:
        """Clear both integrators."""
        self.speed_pi.reset()
        self.current_pi.reset()
        self.voltage_saturated = False

    def step(self, inp: ControlInputs) -> ControlOutput:
        """One control period: compute both loops, then update them with the saturated values.

        Parameters
        ----------
        inp : ControlInputs
            Measurements, reference and limits for this period.

        Returns
        -------
        ControlOutput
            ``v_ref`` in [-V_dc, V_dc] [V], ``i_ref`` in [-i_max, i_max] [A].

        Raises
        ------
        InputError
            A non-finite measurement or reference, ``i_max < 0`` or ``V_dc <= 0`` (named).
        """
        return self.step_values(inp.omega_ref, inp.omega_m, inp.i_a, inp.i_max, inp.V_dc)

    def step_values(self, omega_ref: float, omega_m: float, i_a: float, i_max: float,
                    V_dc: float) -> ControlOutput:
        """:meth:`step` with the inputs as arguments (no :class:`ControlInputs` to build)."""
        _check_common(omega_ref, omega_m, i_a, i_max, V_dc)
        spi = self.speed_pi
        cpi = self.current_pi
        v_ref, i_ref, I_w, u_w, I_i, u_i, u, sat = cascade_step(
            float(omega_ref), float(omega_m), float(i_a), float(i_max), float(V_dc), self.dt,
            self._b_w, self._Ke_ff, spi.Kp, spi.Ki, spi.anti_windup, spi.T_t, spi.integral,
            cpi.Kp, cpi.Ki, cpi.anti_windup, cpi.T_t, cpi.integral)
        if not (math.isfinite(u_w) and math.isfinite(u_i)):
            # only a non-finite integrator gets here (the inputs are checked): name the loop
            bad = spi if not math.isfinite(u_w) else cpi
            raise InputError(f"{bad.name}: non-finite output (integrator {bad.integral!r})")
        spi.integral, spi.last_unsaturated, spi.last_output = I_w, u_w, i_ref
        cpi.integral, cpi.last_unsaturated, cpi.last_output = I_i, u_i, u
        self.voltage_saturated = sat
        return ControlOutput(v_ref=v_ref, i_ref=i_ref)

    def describe(self) -> dict[str, Any]:
        """Gains and settings for the experiment description."""
        return {"kind": self.kind, "dt": self.dt, **dataclasses.asdict(self.gains)}


class OpenLoopController:
    """Open-loop armature voltage (the seed's open-loop step, Fig. 2).

    ``step(v_cmd)`` or ``step(ControlInputs(..., v_cmd=...))`` returns
    ``v_ref = clip(v_cmd, -V_dc, V_dc)`` and ``i_ref = NaN`` (no current loop).

    Parameters
    ----------
    V_dc : float
        DC-link voltage [V] used when ``step`` gets a bare number (the ``ControlInputs``
        form uses its own ``V_dc``); ``inf`` for no limit.
    """

    kind = "open_loop"

    def __init__(self, V_dc: float = math.inf):
        V_dc = float(V_dc)
        if not V_dc > 0.0:
            raise ParameterError(f"V_dc: must be > 0 V, got {V_dc!r}")
        self.V_dc = V_dc

    def reset(self) -> None:
        """Stateless; present for the common interface."""

    def step(self, inp: ControlInputs | float) -> ControlOutput:
        """Clip the commanded voltage [V] to the DC link."""
        if isinstance(inp, ControlInputs):
            v_cmd, v_dc = inp.v_cmd, inp.V_dc
            if not 0.0 < v_dc < math.inf:
                raise InputError(f"controller input V_dc: must be > 0 V, got {v_dc!r}")
        else:
            v_cmd, v_dc = inp, self.V_dc
        if isinstance(v_cmd, bool) or not isinstance(v_cmd, (int, float)) or not math.isfinite(v_cmd):
            raise InputError(f"controller input v_cmd: must be a finite number [V], got {v_cmd!r}")
        return ControlOutput(v_ref=open_loop_step(float(v_cmd), float(v_dc)), i_ref=_NAN)

    def step_values(self, omega_ref: float = _NAN, omega_m: float = _NAN, i_a: float = _NAN,
                    i_max: float = _NAN, V_dc: float | None = None, v_cmd: float = _NAN) -> ControlOutput:
        """:meth:`step` with keyword inputs; only ``v_cmd`` (and ``V_dc``) are used."""
        if V_dc is None:
            return self.step(v_cmd)
        return self.step(ControlInputs(omega_ref, omega_m, i_a, i_max, V_dc, v_cmd))

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "V_dc": self.V_dc}


#: Alias: the brief's name for the open-loop voltage controller.
OpenLoopVoltage = OpenLoopController


@dataclass(frozen=True)
class PIDGains:
    """Gains of the PID speed loop (speed error [rad/s] -> armature voltage [V]).

    Attributes
    ----------
    Kp : float
        Proportional gain [V s/rad].
    Ki : float
        Integral gain [V/rad].
    Kd : float
        Derivative gain [V s^2/rad].
    T_f : float
        Derivative filter time constant [s].
    derivative_on : str
        ``"measurement"`` (derivative of ``-omega_m``: no kick on reference steps) or
        ``"error"`` (textbook, derivative of the error).
    """

    Kp: float
    Ki: float
    Kd: float
    T_f: float
    derivative_on: str = "measurement"

    def __post_init__(self):
        for name in ("Kp", "Ki", "Kd"):
            _number(f"PIDGains.{name}", getattr(self, name), ">=0")
        _number("PIDGains.T_f", self.T_f, ">=0")
        if self.Kd > 0.0 and not self.T_f > 0.0:
            raise ParameterError(f"PIDGains.T_f: must be > 0 s when Kd > 0, got {self.T_f!r}")
        if self.derivative_on not in ("measurement", "error"):
            raise ParameterError(
                f"PIDGains.derivative_on: must be 'measurement' or 'error', got {self.derivative_on!r}")


class SeedPIDDesign(NamedTuple):
    """The recorded PID design for seed 002 (see :func:`seed_pid_gains`)."""

    gains: PIDGains
    rationale: str
    #: Control period the gains were optimised for [s] (the rig's 10 kHz).
    dt: float
    #: Encoder speed window assumed in the design [s] (``sensors.speed_window``).
    speed_window: float
    #: Figures of the true speed for the discrete loop at ``dt`` on the exact ZOH eq. (3)
    #: plant, seed-literal parameters, speed measured over ``speed_window``:
    #: ``rise_time`` (10-90 %) [s], ``settling_time`` (2 % band) [s], ``overshoot`` [%],
    #: ``modulus_margin`` [-], ``peak_voltage`` [V] for a step of ``step_amplitude`` [rad/s].
    predicted: dict[str, float]
    #: The same at ``dt`` with an exact speed measurement.
    predicted_ideal_sensor: dict[str, float]
    #: The same gains in continuous time (:func:`pid_closed_loop_tf`).
    predicted_continuous: dict[str, float]
    #: What the seed claims (Table 2, closed loop).
    claimed: dict[str, float]


_SEED_PID_RATIONALE = """\
Seed 002 PID speed loop, designed on the seed's own transfer function, eq. (3), with its
literal Table 1 parameters (machine file festo_emms_as_70_seed):
    Omega/V_a = Kt / (J L s^2 + (J R + B L) s + (B R + Ke Kt))
              = 0.864 / (9.2736e-7 s^2 + 5.3463e-4 s + 0.46655).
The plant alone is fast and underdamped (poles -288 +- 648j rad/s, zeta 0.41; open-loop
10-90 % rise ~2 ms, not the 0.09 s the seed states), so the claimed closed loop
(rise ~25 ms, settling ~50 ms, overshoot ~5 %) is *slower* than the plant: the PID must
impose a slow, well-damped dominant pair. Structure: parallel PID, derivative filtered
(first order, T_f) and taken on the measurement: acceleration feedback is what makes the
slow dominant pair, and a 429 rad/s reference step gives no derivative kick (on the error
the same response needs Kd/T_f * 429 V at t = 0, beyond V_dc = 400 V).
Design: Nelder-Mead on the logarithms of (Kp, Ki, Kd, T_f), minimising the sum of squared
relative errors of (rise 10-90 %, settling 2 %, overshoot) against (25 ms, 50 ms, 5 %),
on the linear loop exactly as the rig runs it: DCPIDSpeedController at dt = 100 us, the
ZOH-discretised eq. (3) plant, and the rig's encoder speed (angle difference over a 1 ms
window, i.e. a 10-sample moving average, half a millisecond of lag), with the constraint
modulus margin min|1 + L(e^jwT)| >= 0.5 (gain margin >= 2, phase margin >= 29 deg).
Without that constraint the optimum (Kp 0.09, Ki 46.4, Kd 3.39e-3, T_f 0.5 ms) has a fast
closed-loop pair at ~2700 rad/s that the encoder's lag destabilises: the constraint is
active at the optimum and moves the derivative filter to 4.4 ms. The optimiser drives
Kp to zero (an I + filtered-D structure; P on the error only adds a zero and overshoot),
so Kp = 0 is recorded. Rounded gains: Ki 48.2 V/rad, Kd 2.49e-3 V s^2/rad, T_f 4.4 ms.
The three claims cannot all be met by one dominant pair: at 5 % overshoot (zeta ~0.7)
settling/rise is ~2.8, not 2, so the optimum trades rise time for settling. Figures
(true speed): in the rig (10 kHz, encoder window 1 ms) rise 19.5 ms, settling 57.1 ms,
overshoot 4.8 %, modulus margin 0.50; ideal speed sensor at 10 kHz 20.0 ms / 56.3 ms /
4.0 %; continuous time 20.1 ms / 55.9 ms / 3.8 % (dominant poles -72.4 +- 66.5j rad/s,
second pair -330 +- 974j rad/s). Peak voltage for a 0 -> 429.35 rad/s step: 243 V
(< V_dc = 400 V), so the response is linear. Anti-windup: back-calculation at +-V_dc; with
Kp = 0 the tracking is immediate (T_t = 0: the integrator is reset to the value that
reproduces the applied voltage)."""


def seed_pid_gains() -> SeedPIDDesign:
    """The recorded PID gains for the seed 002 speed loop and their design rationale.

    Returns
    -------
    SeedPIDDesign
        ``gains`` (Kp = 0, Ki = 48.2 V/rad, Kd = 2.49e-3 V s^2/rad, T_f = 4.4 ms,
        derivative on the measurement; designed for dt = 100 us with the rig's 1 ms
        encoder speed window), ``rationale`` (text), ``predicted`` (rig),
        ``predicted_ideal_sensor`` (10 kHz, exact speed), ``predicted_continuous`` and
        ``claimed`` figures.
    """
    return SeedPIDDesign(
        gains=PIDGains(Kp=0.0, Ki=48.2, Kd=2.49e-3, T_f=4.4e-3, derivative_on="measurement"),
        rationale=_SEED_PID_RATIONALE,
        dt=1.0e-4,
        speed_window=1.0e-3,
        predicted={"rise_time": 0.01950, "settling_time": 0.05712, "overshoot": 4.77,
                   "modulus_margin": 0.498, "peak_voltage": 242.7, "step_amplitude": 429.35},
        predicted_ideal_sensor={"rise_time": 0.01996, "settling_time": 0.05629, "overshoot": 4.03},
        predicted_continuous={"rise_time": 0.02008, "settling_time": 0.05585, "overshoot": 3.81},
        claimed={"rise_time": 0.025, "settling_time": 0.05, "overshoot": 5.0},
    )


def pid_closed_loop_tf(machine: DCMachineParams, gains: PIDGains):
    """Continuous closed-loop speed transfer function of the PID loop on eq. (3).

    Plant :math:`G = K_t / (J L s^2 + (J R + B L) s + (B R + K_e K_t))` (seed 002, eq. (3)),
    controller :math:`C = K_p + K_i/s + K_d s/(T_f s + 1)`. With the derivative on the error
    :math:`\\Omega/\\Omega^* = CG/(1 + CG)`; with the derivative on the measurement the
    reference only goes through the PI part: :math:`\\Omega/\\Omega^* = C_{PI}G/(1 + CG)`
    (same poles, fewer zeros). Linear: no voltage limit, no Coulomb friction.

    Parameters
    ----------
    machine : DCMachineParams
    gains : PIDGains

    Returns
    -------
    num, den : numpy.ndarray
        Coefficients in ``s``, highest power first.
    """
    import numpy as np

    m = machine
    a = np.array([m.J * m.L, m.J * m.R + m.B * m.L, m.B * m.R + m.Ke * m.Kt])
    Kp, Ki, Kd, Tf = gains.Kp, gains.Ki, gains.Kd, gains.T_f
    c_num = np.array([Kp * Tf + Kd, Kp + Ki * Tf, Ki])      # C = c_num / (s (Tf s + 1))
    c_den = np.array([Tf, 1.0, 0.0])
    den = np.polyadd(np.polymul(c_den, a), m.Kt * c_num)
    if gains.derivative_on == "error":
        num = m.Kt * c_num
    else:
        num = m.Kt * np.polymul([Kp, Ki], [Tf, 1.0])
    return np.trim_zeros(num, "f"), np.trim_zeros(den, "f")


class DCPIDSpeedController:
    """The seed's PID speed loop: speed error -> armature voltage (seed 002, Fig. 1).

    :math:`v_{ref} = K_p e + K_i \\int e\\,dt + K_d \\frac{s}{T_f s + 1} x`, :math:`e =
    \\omega_{ref} - \\omega_m`, :math:`x = -\\omega_m` (or :math:`e`), limited to
    :math:`\\pm V_{dc}` with back-calculation anti-windup. Like the seed, it has no current
    loop and ignores ``i_max`` (``i_ref`` is NaN); the protection acts through the torque
    enable.

    Parameters
    ----------
    machine : DCMachineParams
        Nominal model (not used by the control law; kept for the common interface).
    gains : PIDGains
        Default :func:`seed_pid_gains` ``.gains``.
    dt : float
        Control period [s].
    """

    kind = "pid"

    def __init__(self, machine: DCMachineParams, gains: PIDGains | None = None, dt: float = 1e-4):
        if not isinstance(machine, DCMachineParams):
            raise ParameterError(f"machine: need DCMachineParams, got {type(machine).__name__}")
        gains = seed_pid_gains().gains if gains is None else gains
        if not isinstance(gains, PIDGains):
            raise ParameterError(f"gains: need PIDGains, got {type(gains).__name__}")
        self.machine = machine
        self.gains = gains
        self.dt = _check_dt(dt)
        self._on_measurement = gains.derivative_on == "measurement"
        self.pid = PID(gains.Kp, gains.Ki, gains.Kd, gains.T_f, name="speed PID")

    def reset(self) -> None:
        self.pid.reset()

    def step(self, inp: ControlInputs) -> ControlOutput:
        """One control period (compute, saturate to +-V_dc, update with the applied value).

        Returns
        -------
        ControlOutput
            ``v_ref`` [V] within +-V_dc, ``i_ref`` NaN (no current loop).
        """
        return self.step_values(inp.omega_ref, inp.omega_m, inp.i_a, inp.i_max, inp.V_dc)

    def step_values(self, omega_ref: float, omega_m: float, i_a: float, i_max: float,
                    V_dc: float) -> ControlOutput:
        """:meth:`step` with the inputs as arguments; ``i_a`` and ``i_max`` are only checked."""
        _check_common(omega_ref, omega_m, i_a, i_max, V_dc)
        pid = self.pid
        v, integral, x_lp, started, u_unsat, d = pid_speed_step(
            float(omega_ref), float(omega_m), float(V_dc), self.dt, self._on_measurement,
            pid.Kp, pid.Ki, pid.Kd, pid.T_f, pid.anti_windup, pid.T_t,
            pid.integral, pid._x_lp, pid._started)
        if not math.isfinite(u_unsat):
            raise InputError(f"{pid.name}: non-finite output (integrator {pid.integral!r})")
        pid.integral, pid._x_lp, pid._started = integral, x_lp, started
        pid.last_unsaturated, pid.last_output, pid.last_derivative = u_unsat, v, d
        return ControlOutput(v_ref=v, i_ref=_NAN)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "dt": self.dt, **dataclasses.asdict(self.gains)}


CONTROLLER_KINDS = ("cascade", "pid", "open_loop")
_CASCADE_DESIGN_KEYS = ("omega_c", "omega_s", "back_emf_ff")
_CASCADE_GAIN_KEYS = ("Kp_i", "Ki_i", "Kp_w", "Ki_w", "b_w")
_PID_KEYS = ("Kp", "Ki", "Kd", "T_f", "derivative_on")


def _unknown(kind: str, given: Mapping[str, Any], known: tuple[str, ...]) -> None:
    bad = sorted(set(given) - set(known))
    if bad:
        raise ParameterError(
            f"controller {kind!r}: unknown gain(s) {', '.join(bad)}; "
            f"known: {', '.join(known) if known else '(none)'}")


def make_controller(kind: str, machine: MachineSpec | DCMachineParams, dt: float, **gains):
    """Build a controller by name, with its gains designed from the nominal machine.

    Parameters
    ----------
    kind : str
        ``"cascade"`` (:class:`DCCascadeController`; gains ``omega_c``, ``omega_s``,
        ``back_emf_ff`` for the design and/or explicit ``Kp_i``, ``Ki_i``, ``Kp_w``,
        ``Ki_w``, ``b_w``; explicit gains replace the designed ones, the others, ``b_w``
        included, keep their designed values), ``"pid"`` (:class:`DCPIDSpeedController`; ``Kp``, ``Ki``, ``Kd``,
        ``T_f``, ``derivative_on``, defaults :func:`seed_pid_gains`) or ``"open_loop"``
        (:class:`OpenLoopController`; no gains, ``V_dc`` from ``machine.converter``).
    machine : MachineSpec or DCMachineParams
        Nominal machine (a DC machine).
    dt : float
        Control period [s].
    **gains
        Overrides, see ``kind``.

    Returns
    -------
    DCCascadeController | DCPIDSpeedController | OpenLoopController

    Raises
    ------
    ParameterError
        Unknown ``kind`` or gain name, non-DC machine, invalid value.
    """
    if isinstance(machine, MachineSpec):
        if machine.machine != "dc" or not isinstance(machine.parameters, DCMachineParams):
            raise ParameterError(
                f"controller {kind!r}: needs a DC machine, got machine type {machine.machine!r}")
        params, v_dc = machine.parameters, machine.converter.V_dc
    elif isinstance(machine, DCMachineParams):
        params, v_dc = machine, math.inf
    else:
        raise ParameterError(f"machine: need MachineSpec or DCMachineParams, got {type(machine).__name__}")
    if kind == "cascade":
        _unknown(kind, gains, _CASCADE_DESIGN_KEYS + _CASCADE_GAIN_KEYS)
        design = CascadeGains.design(params, **{k: gains[k] for k in _CASCADE_DESIGN_KEYS if k in gains})
        explicit = {k: gains[k] for k in _CASCADE_GAIN_KEYS if k in gains}
        if explicit:
            design = dataclasses.replace(design, **explicit)
        return DCCascadeController(params, design, dt)
    if kind == "pid":
        _unknown(kind, gains, _PID_KEYS)
        g = seed_pid_gains().gains
        if gains:
            g = dataclasses.replace(g, **gains)
        return DCPIDSpeedController(params, g, dt)
    if kind == "open_loop":
        _unknown(kind, gains, ())
        _check_dt(dt)
        return OpenLoopController(v_dc)
    raise ParameterError(f"controller kind: unknown {kind!r}; known: {', '.join(CONTROLLER_KINDS)}")
