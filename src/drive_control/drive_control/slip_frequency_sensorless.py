"""Slip-frequency sensorless speed control of the induction motor (seed 001, §9.3.2, eqs. (9.24)-(9.25), Fig. 9-14).

Seed 001: "the inverter frequency is controlled so that the vector control conditions are
satisfied by estimating a slip frequency from the stator current transformed to the
synchronously rotating coordinates (d-q axis) system" (9.24), "and the motor speed is
indirectly estimated by the inverter frequency and the estimated slip frequency" (9.25)::

    omega_sl^ = (R_r / L_r) i_sq / i_sd                          (9.24)
    omega_r^  = omega_s - omega_sl^                              (9.25)

(the OCR'd (9.24) keeps only ``R_r`` and ``i_sq``; the form above is the slip relation of
rotor-flux orientation, ``omega_sl = i_sq / (tau_r i_sd)``, which is what the text describes;
``omega_s`` is the inverter frequency, ``omega_r`` the electrical rotor speed ``p omega_m``).

The d-q frame is the rotor-flux frame. It is found from the measured fundamentals: the
current ``i_s`` and the applied voltage ``v_s`` are turned into the inverter's rotating
frame (angle ``theta_s``) and low-pass filtered (corner ``omega_f``), giving the phasors
``I`` and ``V``; the steady-state stator equation gives the stator and rotor flux phasors::

    Psi_s = (V - R_s I) / (j omega_s),    Psi_r = (L_r / L_m) (Psi_s - sigma L_s I)

and ``i_sd + j i_sq = I conj(Psi_r) / |Psi_r|``. Below ``omega_min`` the stator equation
carries no flux information and the slip estimate is held; so it is while the flux builds
up (``|Psi_r| < psi_min``), and it is limited to ``+-omega_sl_max``.

:class:`SlipFrequencySensorlessDrive` closes the loop as Fig. 9-14 does: the estimated slip
is fed back to the inverter frequency, ``omega_s = p omega_m* + omega_sl^``, so the
estimated speed (9.25) equals the command and the true speed is off by the slip error
``(omega_sl^ - omega_sl) / p``. The voltage comes from
:class:`drive_control.vf_control.VfController` with the automatic (IR) boost, which holds
the stator flux (the "stator flux-controlled" drive of Fig. 9-16), and the dead-time
feed-forward. The speed command is rate-limited (``accel``).
"""

from __future__ import annotations

import cmath
import math

from drive_core.errors import InputError, ParameterError
from drive_core.machines import InductionMachineParams
from drive_plant.im_plant import clarke

from .vf_control import VfConfig, VfController


class SlipFrequencyEstimator:
    """Slip frequency (9.24) and speed (9.25) from the measured current and voltage.

    Parameters
    ----------
    params : InductionMachineParams
        The drive's nominal machine (``Rs``, ``Rr``, ``Lls``, ``Llr``, ``Lm``, ``p``).
    dt : float
        Sampling period [s].
    omega_f : float
        Corner of the phasor filters in the rotating frame [rad/s].
    omega_min : float
        Below this stator frequency [rad/s] the slip estimate is held.
    psi_min : float
        Below this rotor-flux magnitude [V s] (magnetising) the slip estimate is held.
    omega_sl_max : float
        Limit of the slip estimate [rad/s] (twice the rig motor's rated 2.7 Hz by default).

    Attributes
    ----------
    I, V : complex
        Filtered current and voltage phasors in the inverter frame [A, V].
    i_sd, i_sq : float
        Current in the estimated rotor-flux frame [A].
    psi_r : float
        Rotor-flux magnitude [V s].
    omega_sl : float
        Slip frequency estimate (9.24) [rad/s].
    omega_r : float
        Electrical speed estimate (9.25) [rad/s].
    """

    def __init__(self, params: InductionMachineParams, dt: float, omega_f: float = 2.0 * math.pi * 1.0,
                 omega_min: float = 2.0 * math.pi * 0.5, psi_min: float = 0.3,
                 omega_sl_max: float = 2.0 * math.pi * 6.0):
        if not isinstance(params, InductionMachineParams):
            raise ParameterError(f"slip_frequency: expected InductionMachineParams, got "
                                 f"{type(params).__name__}")
        for name, v in (("dt", dt), ("omega_f", omega_f), ("omega_min", omega_min),
                        ("psi_min", psi_min), ("omega_sl_max", omega_sl_max)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"slip_frequency: {name} must be finite and > 0, got {v!r}")
        self.params = params
        self.dt = float(dt)
        self.omega_min = float(omega_min)
        self.psi_min = float(psi_min)
        self.omega_sl_max = float(omega_sl_max)
        self._a = 1.0 - math.exp(-omega_f * self.dt)
        self._sigma_Ls = params.Ls - params.Lm ** 2 / params.Lr
        self.I = 0j
        self.V = 0j
        self.i_sd = self.i_sq = self.psi_r = 0.0
        self.omega_sl = 0.0
        self.omega_r = 0.0

    @property
    def omega_m(self) -> float:
        """Mechanical speed estimate ``omega_r^ / p`` [rad/s]."""
        return self.omega_r / self.params.p

    def step(self, theta_s: float, omega_s: float, i_s: complex, v_s: complex) -> float:
        """One period; returns the electrical speed estimate ``omega_r^`` (9.25) [rad/s].

        Parameters
        ----------
        theta_s : float
            Inverter (reference) angle at ``t_k`` [rad].
        omega_s : float
            Inverter frequency over the period that ended at ``t_k`` [rad/s].
        i_s : complex
            Measured stator current ``i_alpha + j i_beta`` at ``t_k`` [A].
        v_s : complex
            Applied stator voltage, average over ``(t_{k-1}, t_k)`` [V].
        """
        try:
            th, w = float(theta_s), float(omega_s)
            i_s, v_s = complex(i_s), complex(v_s)
        except (TypeError, ValueError):
            raise InputError(f"slip_frequency.step: malformed input {theta_s!r}, {omega_s!r}, "
                             f"{i_s!r}, {v_s!r}") from None
        if not (math.isfinite(th) and math.isfinite(w) and cmath.isfinite(i_s) and cmath.isfinite(v_s)):
            raise InputError(f"slip_frequency.step: non-finite input theta_s={theta_s!r}, "
                             f"omega_s={omega_s!r}, i_s={i_s!r}, v_s={v_s!r}")
        a = self._a
        self.I += a * (i_s * cmath.exp(-1j * th) - self.I)
        # the voltage average is centred half a period before t_k
        self.V += a * (v_s * cmath.exp(-1j * (th - 0.5 * w * self.dt)) - self.V)
        P = self.params
        if abs(w) >= self.omega_min:
            psi_s = (self.V - P.Rs * self.I) / (1j * w)
            psi_r = (P.Lr / P.Lm) * (psi_s - self._sigma_Ls * self.I)
            m = abs(psi_r)
            if m > 0.0:
                idq = self.I * psi_r.conjugate() / m
                self.i_sd, self.i_sq, self.psi_r = idq.real, idq.imag, m
                if m >= self.psi_min and self.i_sd > 0.0:
                    w_sl = (P.Rr / P.Lr) * self.i_sq / self.i_sd              # (9.24)
                    lim = self.omega_sl_max
                    self.omega_sl = lim if w_sl > lim else (-lim if w_sl < -lim else w_sl)
        self.omega_r = w - self.omega_sl                                     # (9.25)
        return self.omega_r


class SlipFrequencySensorlessDrive:
    """Sensorless speed control with slip-frequency feedback (module docstring, Fig. 9-14).

    Parameters
    ----------
    params : InductionMachineParams
        The drive's nominal machine.
    vf : VfConfig
        Voltage law (use ``boost="ir"`` with the drive's ``Rs``; dead-time feed-forward).
    dt : float
        Control period [s].
    accel : float
        Rate limit of the speed command [rad/s^2] (mechanical).
    omega_f : float
        Phasor filter corner of the estimator [rad/s].
    """

    def __init__(self, params: InductionMachineParams, vf: VfConfig, dt: float,
                 accel: float = 300.0, omega_f: float = 2.0 * math.pi * 1.0):
        if isinstance(accel, bool) or not isinstance(accel, (int, float)) or not math.isfinite(accel) \
                or accel <= 0:
            raise ParameterError(f"slip_frequency: accel must be finite and > 0 rad/s^2, got {accel!r}")
        self.params = params
        self.vf = VfController(vf, dt)
        self.estimator = SlipFrequencyEstimator(params, dt, omega_f=omega_f)
        self.dt = float(dt)
        self.accel = float(accel)
        self.omega_m_cmd = 0.0       # rate-limited speed command [rad/s]
        self.omega_s = 0.0           # inverter frequency of the last period [rad/s]

    def step(self, omega_m_ref: float, i_abc, v_abc) -> tuple[float, float, float]:
        """One control period.

        Parameters
        ----------
        omega_m_ref : float
            Speed reference [rad/s] (mechanical).
        i_abc : (float, float, float)
            Measured phase currents at ``t_k`` [A].
        v_abc : (float, float, float)
            Applied phase voltages, average over ``(t_{k-1}, t_k)`` [V].

        Returns
        -------
        (float, float, float)
            Phase voltage references for ``(t_k, t_{k+1})`` [V].
        """
        ref = float(omega_m_ref)
        if not math.isfinite(ref):
            raise InputError(f"slip_frequency.step: omega_m_ref must be finite, got {omega_m_ref!r}")
        try:
            i_s = complex(*clarke(*(float(x) for x in i_abc)))
            v_s = complex(*clarke(*(float(x) for x in v_abc)))
        except (TypeError, ValueError):
            raise InputError(f"slip_frequency.step: need three currents and three voltages, got "
                             f"{i_abc!r}, {v_abc!r}") from None
        self.estimator.step(self.vf.theta, self.omega_s, i_s, v_s)
        d = self.accel * self.dt
        self.omega_m_cmd += max(-d, min(d, ref - self.omega_m_cmd))
        # (9.25) closed: omega_r^ = omega_s - omega_sl^ = p omega_m*
        self.omega_s = self.params.p * self.omega_m_cmd + self.estimator.omega_sl
        return self.vf.step(self.omega_s, i_abc)
