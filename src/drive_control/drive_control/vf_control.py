"""V/f control of the induction motor with low-speed voltage boost and dead-time compensation
(seed 001, §9.2.2, Fig. 9-9).

Seed 001 (§9.2.2): "a direct application of this steady-state approach [the identified
equivalent circuit] is an automatic boosting function at low speed in a V/f
inverter-supplied induction motor drive ... The dead-time compensation of the inverter also
prevents torque in the low-speed range from decreasing, since the dead time gives the
effect in the fundamental component." The OCR'd text gives no formulas; the standard
forms are rebuilt here:

* **V/f law** (stator-frequency command ``omega_s`` [rad/s], reference angle
  ``theta = integral omega_s dt``)::

      v_s* = j omega_s psi_n exp(j theta),   psi_n = V_n / omega_n

  (amplitude ``V_n f / f_n``); ``boost="none"``.
* **Fixed boost** (``boost="fixed"``): the amplitude ``V_0 + (V_n - V_0) f / f_n``.
* **Automatic boost, IR compensation** (``boost="ir"``): the amplitude is raised by the
  stator drop of the identified ``R_s`` so that the stator flux stays at ``psi_n`` whatever
  the load (the steady-state stator equation ``V_s = R_s I_s + j omega_s Psi_s`` with
  ``|Psi_s| = psi_n``). With ``i_p``, ``i_q`` the parts of the current in phase and in
  quadrature with the voltage::

      |v_s*| = R_s^ i_p + sqrt((omega_s psi_n)^2 - (R_s^ i_q)^2),   v_s* along j exp(j theta)

  ``i_s_f`` (giving ``i_p``, ``i_q``) is the measured current low-pass filtered in the
  rotating frame (corner ``omega_f``), i.e. its fundamental, turned to the centre of the
  coming period. (The vector form ``v_s* = j omega_s psi_n exp(j theta) + R_s^ i_s_f``
  cancels the stator's damping with the exact ``R_s`` and is unstable on the rig's motor.)
* **Dead-time compensation** (``dead_time_compensation=True``): each leg of the rig's
  inverter loses ``dv = t_d f_pwm V_dc + V_device`` against its current,
  ``-sign(i_x) dv`` (:class:`drive_plant.im_plant.ThreePhaseInverter`, the formula imported
  from :func:`drive_plant.plant_kernels.voltage_error`, not copied); the feed-forward adds
  ``+sign(i_x) dv`` to each phase reference, with the sign of the measured phase current
  at the sampling instant (``sign_from="measured"``, what the inverter's error follows) or
  of its filtered fundamental (``"fundamental"``).

The controller is a pure core with one :meth:`VfController.step` per control period: the
current sample at ``t_k`` in, the phase voltage references for ``(t_k, t_{k+1})`` out.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

from drive_core.errors import InputError, ParameterError
from drive_core.machines import ConverterParams
from drive_plant.im_plant import ThreePhaseInverter, clarke, inverse_clarke
from drive_plant.plant_kernels import voltage_error

BOOSTS = ("none", "fixed", "ir")


def dead_time_voltage_error(converter: ConverterParams) -> float:
    """Per-leg dead-time and device-drop voltage error ``t_d f_pwm V_dc + V_device`` [V] of the
    rig's three-phase inverter (:class:`drive_plant.im_plant.ThreePhaseInverter`)."""
    return ThreePhaseInverter(converter).dv_error


def dead_time_compensation(i_abc, dv_error: float) -> tuple[float, float, float]:
    """Feed-forward ``+sign(i_x) dv_error`` per phase [V]: minus the plant's error
    :func:`drive_plant.plant_kernels.voltage_error` (0 at zero current)."""
    return tuple(-voltage_error(float(i), float(dv_error)) for i in i_abc)


@dataclass(frozen=True)
class VfConfig:
    """Settings of :class:`VfController`.

    Attributes
    ----------
    V_n : float
        Rated phase voltage amplitude [V] (``sqrt(2/3) V_line,rms``).
    f_n : float
        Rated frequency [Hz].
    boost : str
        ``"none"``, ``"fixed"`` or ``"ir"`` (module docstring).
    V_0 : float
        Fixed boost at zero frequency [V] (``boost="fixed"``).
    Rs : float
        The drive's stator resistance [ohm] (``boost="ir"``; the identified value).
    dead_time_compensation : bool
        Add the dead-time feed-forward.
    dv_error : float
        Per-leg voltage error to compensate [V] (:func:`dead_time_voltage_error`).
    omega_f : float
        Corner of the current filter in the rotating frame [rad/s].
    sign_from : str
        Sign of the dead-time feed-forward from the ``"measured"`` phase currents at
        ``t_k`` (the instant whose sign the inverter's error follows) or from their filtered
        ``"fundamental"`` (robust to noise and ripple at the zero crossings, but it lags in
        transients).
    """

    V_n: float
    f_n: float
    boost: str = "none"
    V_0: float = 0.0
    Rs: float = 0.0
    dead_time_compensation: bool = False
    dv_error: float = 0.0
    omega_f: float = 2.0 * math.pi * 1.0
    sign_from: str = "measured"

    def __post_init__(self):
        for name in ("V_n", "f_n", "omega_f"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"vf_control: {name} must be finite and > 0, got {v!r}")
        for name in ("V_0", "Rs", "dv_error"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ParameterError(f"vf_control: {name} must be finite and >= 0, got {v!r}")
        if self.boost not in BOOSTS:
            raise ParameterError(f"vf_control: boost must be one of {BOOSTS}, got {self.boost!r}")
        if self.boost == "ir" and not self.Rs > 0:
            raise ParameterError("vf_control: boost='ir' needs the stator resistance Rs > 0")
        if self.sign_from not in ("measured", "fundamental"):
            raise ParameterError(f"vf_control: sign_from must be 'measured' or 'fundamental', "
                                 f"got {self.sign_from!r}")
        if self.dead_time_compensation and not self.dv_error > 0:
            raise ParameterError("vf_control: dead_time_compensation needs dv_error > 0 V")

    @property
    def psi_n(self) -> float:
        """Stator flux of the V/f law ``V_n / omega_n`` [V s]."""
        return self.V_n / (2.0 * math.pi * self.f_n)


class VfController:
    """V/f control with boost and dead-time compensation (module docstring).

    Parameters
    ----------
    config : VfConfig
    dt : float
        Control period [s].

    Attributes
    ----------
    theta : float
        Reference angle at ``t_k`` [rad].
    i_dq_f : complex
        Filtered current in the rotating frame of ``theta`` [A].
    v_s : complex
        Last reference vector, before the dead-time feed-forward [V].
    """

    def __init__(self, config: VfConfig, dt: float):
        if not isinstance(config, VfConfig):
            raise ParameterError(f"vf_control: config must be a VfConfig, got {type(config).__name__}")
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
            raise ParameterError(f"vf_control: dt must be finite and > 0 s, got {dt!r}")
        self.cfg = config
        self.dt = float(dt)
        self.theta = 0.0
        self.i_dq_f = 0j
        self.v_s = 0j
        self._a = 1.0 - math.exp(-config.omega_f * self.dt)

    def amplitude(self, omega_s: float) -> float:
        """Open-loop voltage amplitude of the V/f law (with the fixed boost) [V]."""
        c = self.cfg
        f = abs(omega_s) / (2.0 * math.pi)
        if c.boost == "fixed":
            return c.V_0 + (c.V_n - c.V_0) * f / c.f_n
        return c.V_n * f / c.f_n

    def step(self, omega_s: float, i_abc) -> tuple[float, float, float]:
        """One control period.

        Parameters
        ----------
        omega_s : float
            Stator (inverter) angular frequency for the coming period [rad/s].
        i_abc : (float, float, float)
            Measured phase currents at ``t_k`` [A].

        Returns
        -------
        (float, float, float)
            Phase voltage references ``va*, vb*, vc*`` for ``(t_k, t_{k+1})`` [V].
        """
        try:
            w = float(omega_s)
            i3 = tuple(float(x) for x in i_abc)
        except (TypeError, ValueError):
            raise InputError(f"vf_control.step: need a number omega_s and three currents, got "
                             f"{omega_s!r}, {i_abc!r}") from None
        if len(i3) != 3 or not all(math.isfinite(x) for x in (w, *i3)):
            raise InputError(f"vf_control.step: non-finite or malformed input omega_s={omega_s!r}, "
                             f"i_abc={i_abc!r}")
        c = self.cfg
        ia, ib = clarke(*i3)
        rot = cmath.exp(-1j * self.theta)
        self.i_dq_f += self._a * (complex(ia, ib) * rot - self.i_dq_f)
        th_mid = self.theta + 0.5 * w * self.dt
        u = cmath.exp(1j * th_mid)
        sgn = 1.0 if w >= 0.0 else -1.0
        if c.boost == "ir":
            # |v - Rs i_f| = |omega_s| psi_n along the voltage direction (in phase / quadrature)
            i_rel = self.i_dq_f * (-1j * sgn)          # current relative to the voltage axis
            e = abs(w) * c.psi_n
            i_p, i_q = i_rel.real, i_rel.imag
            r = e * e - (c.Rs * i_q) ** 2
            amp = c.Rs * i_p + math.sqrt(r) if r > 0.0 else c.Rs * i_p
            v = 1j * sgn * max(amp, 0.0) * u
        else:
            v = 1j * sgn * self.amplitude(w) * u
        self.v_s = v
        v_abc = inverse_clarke(v.real, v.imag)
        if c.dead_time_compensation:
            if c.sign_from == "fundamental":
                i_f = self.i_dq_f * cmath.exp(1j * self.theta)     # fundamental at t_k
                i_sign = inverse_clarke(i_f.real, i_f.imag)
            else:
                i_sign = i3
            comp = dead_time_compensation(i_sign, c.dv_error)
            v_abc = tuple(x + d for x, d in zip(v_abc, comp))
        self.theta = math.remainder(self.theta + w * self.dt, 2.0 * math.pi)
        return v_abc
