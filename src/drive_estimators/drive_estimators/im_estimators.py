"""Parameter estimators of the induction-motor rig: thermal, deep bar, global (seed 000 §III).

Seed 000 (Durán et al. 2006, ``shared/seeds/000_5ea011426aee482d.txt``), section III and
Fig. 5. Pure modules (no rclpy); the plant's cores :mod:`drive_plant.thermal` and
:mod:`drive_plant.deep_bar` are reused as the estimators' models (the nominal model: the
controller's machine file and default thermal/ladder parameters, possibly detuned). The
per-period arithmetic is compiled once in :mod:`drive_plant.im_kernels`
(``thermal_estimator_step``, ``global_estimator_step``, ``deep_bar_estimate``): the classes
validate, hold the state and call them, as the fused composed run does.

Inputs: the controller's RFOC variables, per control period ``dt`` -- ``i_d``, ``i_q`` [A]
(stator current in the rotor-flux frame, amplitude-invariant), ``imr`` [A] (``|i_mr|``),
``omega_mr`` [rad/s] (electrical angular speed of the rotor flux, the stator frequency) and
``omega_m`` [rad/s] (mechanical speed; the controller's *estimate* in the sensorless drive).

:class:`ThermalEstimator` -- the two-node network of eq. (2) fed by those variables:

* stator Joule loss from ``|i_s|^2 = i_d^2 + i_q^2``;
* rotor Joule loss from the rotor current referred to the stator. In the rotor-flux frame
  ``i_r = (psi_r - Lm i_s)/Lr`` with ``psi_r = Lm |i_mr|`` on d, so
  ``|i_r|^2 = (Lm/Lr)^2 ((|i_mr| - i_d)^2 + i_q^2)``, which in steady state (``|i_mr| = i_d``)
  is the ``i_q``-derived ``(Lm/Lr)^2 i_q^2``;
* iron losses from the stator frequency ``omega_s = omega_mr`` and the slip frequency
  ``omega_r = omega_mr - P omega_m`` (hysteresis ∝ f, eddy currents ∝ f^2);
* conductances from ``|omega_m|``.

The thermal step ``period`` is slower than the electrical one ("the step size of the thermal
model can be higher ... due to the higher thermal time constant"): the inputs are averaged
over the period -- ``|i_s|^2``, ``|i_r|^2`` and ``|omega_m|`` arithmetically (the losses and
conductances are linear in them), the frequencies as the *loss-equivalent* frequency
``w_eq`` with ``k_H w_eq + k_F w_eq^2 = mean(k_H |w| + k_F w^2)``, so the mean iron loss is
exact -- and :meth:`drive_plant.thermal.ThermalNetwork.step` advances exactly over the
period with them held. Outputs ``theta_s``, ``theta_r`` [degC] and ``Rs`` (copper law),
``Rr`` (aluminium law, DC) at those temperatures; they change once per thermal step.

:class:`DeepBarEstimator` -- the fitted three-section ladder (``deep_bar.DeepBarRotor``):
``Rr``, ``Lr = Lm + Llr`` at the present slip frequency ``f_r = |omega_r|/(2 pi)`` (clipped to
``f_max``, the fit range) and the rotor temperature.

:class:`GlobalEstimator` -- Fig. 5: ``Rs`` from the stator temperature only (the skin effect
in the stator is neglected), ``Rr`` and ``Lr`` from the deep-bar model evaluated at the
thermal model's rotor temperature (the heating changes the bar conductivity; the extra
losses of the skin effect hardly change the temperature, so the thermal model uses the DC
rotor resistance, as the seed says). Either model can be switched off (the paper's
"without thermal model" experiment of Fig. 10, "without skin-effect estimation" of Fig. 11):

=============  ====================================  =================================
thermal        deep bar on                           deep bar off
=============  ====================================  =================================
on             Rs(θs); Rr, Lr = deep bar(f_r, θr)    Rs(θs); Rr(θr) DC; Lr nominal
off            Rs nominal; Rr, Lr = deep bar(f_r,    Rs, Rr, Lr nominal (constant)
               θ0) at the fixed initial temperature
=============  ====================================  =================================

"Nominal" is the machine file's value (at ``T_ref``). Assumptions where the seed is silent:
the deep-bar model runs every call (or every ``deep_bar_period`` on the mean slip frequency),
the thermal model every ``thermal_period``; the temperatures start at ``theta_s0``,
``theta_r0`` (default: the ambient); the ambient is ``ThermalParams.T_ambient`` unless given.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from drive_core.errors import InputError, ParameterError
from drive_core.im_params import DeepBarRotorParams, LadderParams, ThermalParams
from drive_core.machines import InductionMachineParams
import numpy as np

from drive_plant import im_kernels as imk
from drive_plant.deep_bar import DeepBarRotor
from drive_plant.thermal import ThermalNetwork

__all__ = ["ParameterUpdate", "rfoc_thermal_inputs", "equivalent_frequency", "ThermalEstimator",
           "DeepBarEstimator", "GlobalEstimator", "ESTIMATOR_MODES"]

_TWO_PI = 2.0 * math.pi

#: estimator modes of :meth:`GlobalEstimator.from_mode`: (thermal, deep_bar)
ESTIMATOR_MODES = {"global": (True, True), "thermal": (True, False),
                   "deep_bar": (False, True), "none": (False, False)}


def _finite(name: str, value) -> float:
    if isinstance(value, bool):
        raise InputError(f"{name}: must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise InputError(f"{name}: must be finite, got {value!r}")
    return v


def _param_positive(name: str, value, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(f"{name}: must be a finite number, got {value!r}")
    v = float(value)
    if v < 0.0 or (v == 0.0 and not allow_zero):
        raise ParameterError(f"{name}: must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return v


@dataclass(frozen=True)
class ParameterUpdate:
    """Parameters for the simulated motor (Fig. 5) and the temperatures behind them.

    ``Rs`` [ohm] stator resistance, ``Rr`` [ohm] rotor resistance referred to the stator,
    ``Lr`` [H] rotor self inductance ``Lm + Llr``, ``T_stator``, ``T_rotor`` [degC] the
    representative temperatures (constant when the thermal model is off).
    """

    Rs: float
    Rr: float
    Lr: float
    T_stator: float
    T_rotor: float

    def to_mapping(self) -> dict:
        return asdict(self)


def rfoc_thermal_inputs(params: InductionMachineParams, i_d: float, i_q: float, imr: float,
                        omega_mr: float, omega_m: float, Lr: float | None = None):
    """Thermal-network inputs from the RFOC variables.

    Returns
    -------
    (is_sq, ir_sq, omega_s, omega_r) : tuple of float
        ``|i_s|^2 = i_d^2 + i_q^2`` [A^2]; ``|i_r|^2 = (Lm/Lr)^2 ((|i_mr| - i_d)^2 + i_q^2)``
        [A^2]; stator ``omega_s = omega_mr`` and slip ``omega_r = omega_mr - P omega_m``
        angular frequencies [rad/s] (signed).
    """
    Lr = params.Lr if Lr is None else Lr
    k = params.Lm / Lr
    is_sq = i_d * i_d + i_q * i_q
    ird = imr - i_d
    ir_sq = k * k * (ird * ird + i_q * i_q)
    return is_sq, ir_sq, omega_mr, omega_mr - params.p * omega_m


def equivalent_frequency(k_H: float, k_F: float, loss: float) -> float:
    """``w >= 0`` with ``k_H w + k_F w^2 = loss`` (the loss-equivalent frequency) [rad/s]
    (compiled: :func:`drive_plant.im_kernels.equivalent_frequency`)."""
    return imk.equivalent_frequency(float(k_H), float(k_F), float(loss))


class ThermalEstimator:
    """Two-node thermal model fed by the RFOC variables (seed 000 §III.A, eq. (2)).

    Parameters
    ----------
    params : InductionMachineParams
        Nominal machine (``Rs``, ``Rr`` at ``T_ref``; ``Lm``, ``Lr``, ``p``).
    thermal : ThermalParams, optional
        Thermal network (default ``ThermalParams()``; its ``T_ref`` is set to ``params.T_ref``
        when it differs).
    period : float
        Thermal step [s], > 0; the inputs are averaged over it. The model steps on the first
        call that completes a period (periods shorter than the call's ``dt`` mean every call).
    theta_s0, theta_r0 : float, optional
        Initial temperatures [degC] (default: the ambient).
    theta_a : float, optional
        Ambient [degC] (default ``thermal.T_ambient``).
    """

    def __init__(self, params: InductionMachineParams, thermal: ThermalParams | None = None,
                 period: float = 1.0, theta_s0: float | None = None,
                 theta_r0: float | None = None, theta_a: float | None = None):
        if not isinstance(params, InductionMachineParams):
            raise ParameterError(f"ThermalEstimator.params: must be InductionMachineParams, "
                                 f"got {type(params).__name__}")
        thermal = ThermalParams() if thermal is None else thermal
        if not isinstance(thermal, ThermalParams):
            raise ParameterError(f"ThermalEstimator.thermal: must be ThermalParams, got {type(thermal).__name__}")
        if thermal.T_ref != params.T_ref:
            thermal = thermal.replace(T_ref=params.T_ref)
        self.params = params
        self.thermal = thermal
        self.period = _param_positive("ThermalEstimator.period", period)
        self.theta_a = float(thermal.T_ambient if theta_a is None else _finite("ThermalEstimator.theta_a", theta_a))
        self.network = ThermalNetwork(thermal, params.Rs, params.Rr,
                                      theta_s=self.theta_a if theta_s0 is None else theta_s0,
                                      theta_r=self.theta_a if theta_r0 is None else theta_r0)
        self.steps = 0
        #: compiled parameters (drive_plant.im_kernels.THERMAL_FIELDS, ESTIMATOR_FIELDS)
        self.tq = imk.thermal_parameters(thermal, params.Rs, params.Rr)
        self.ep = np.array([1.0, 0.0, self.period, self.theta_a, float(params.p), params.Lm, 0.0, 0.0])
        self._clear()

    def kernel_state(self) -> np.ndarray:
        """:data:`drive_plant.im_kernels.ESTIMATOR_STATE` (the thermal part; nominal ``Rs, Rr, Lr``)."""
        n, P = self.network, self.params
        return np.array([self._t, self._is, self._ir, self._Fs, self._Fr, self._wm, n.theta_s,
                         n.theta_r, P.Rs, P.Rr, P.Lr, float(self.steps), 0.0, 0.0])

    def set_kernel_state(self, xe: np.ndarray) -> None:
        v = xe.tolist()
        self._t, self._is, self._ir, self._Fs, self._Fr, self._wm = v[0:6]
        self.network.theta_s, self.network.theta_r = v[6], v[7]
        self.steps = int(v[11])

    def _clear(self) -> None:
        self._t = 0.0
        self._is = self._ir = self._Fs = self._Fr = self._wm = 0.0

    # -- outputs ------------------------------------------------------------------------
    @property
    def theta_s(self) -> float:
        """Stator representative temperature [degC]."""
        return self.network.theta_s

    @property
    def theta_r(self) -> float:
        """Rotor representative temperature [degC]."""
        return self.network.theta_r

    @property
    def Rs(self) -> float:
        """Stator resistance at ``theta_s`` [ohm] (copper law)."""
        return self.network.Rs

    @property
    def Rr(self) -> float:
        """DC rotor resistance at ``theta_r`` [ohm] (aluminium law)."""
        return self.network.Rr

    def inputs(self, i_d, i_q, imr, omega_mr, omega_m, Lr=None):
        """:func:`rfoc_thermal_inputs` with this estimator's machine."""
        return rfoc_thermal_inputs(self.params, i_d, i_q, imr, omega_mr, omega_m, Lr)

    # -- step ---------------------------------------------------------------------------
    def step(self, dt: float, i_d: float, i_q: float, imr: float, omega_mr: float,
             omega_m: float, Lr: float | None = None) -> bool:
        """Accumulate one electrical period; advance the network when a thermal period is full.

        Parameters
        ----------
        dt : float
            Electrical (control) period [s], > 0.
        i_d, i_q, imr, omega_mr, omega_m : float
            RFOC variables (see the module docstring).
        Lr : float, optional
            Present rotor inductance [H] for the rotor-current conversion (default nominal).

        Returns
        -------
        bool
            True when the thermal model stepped (temperatures and resistances changed).
        """
        dt = _finite("ThermalEstimator.dt", dt)
        if not dt > 0.0:
            raise InputError(f"ThermalEstimator.dt: must be > 0 s, got {dt!r}")
        vals = [_finite(f"ThermalEstimator.{n}", v) for n, v in
                (("i_d", i_d), ("i_q", i_q), ("imr", imr), ("omega_mr", omega_mr), ("omega_m", omega_m))]
        Lr = self.params.Lr if Lr is None else _finite("ThermalEstimator.Lr", Lr)
        xe = self.kernel_state()
        stepped = imk.thermal_estimator_step(xe, self.ep, self.tq, dt, *vals, Lr)
        self.set_kernel_state(xe)
        return bool(stepped)

    def flush(self) -> None:
        """Advance the network over the accumulated time (no-op if nothing accumulated;
        compiled: :func:`drive_plant.im_kernels.thermal_estimator_flush`)."""
        xe = self.kernel_state()
        imk.thermal_estimator_flush(xe, self.ep, self.tq)
        self.set_kernel_state(xe)

    def steady_state(self, i_d, i_q, imr, omega_mr, omega_m) -> tuple[float, float]:
        """Steady temperatures [degC] for constant RFOC variables (the network's analytical one)."""
        is_sq, ir_sq, w_s, w_r = self.inputs(i_d, i_q, imr, omega_mr, omega_m)
        u = self.network.inputs(is_sq, ir_sq, w_s, w_r, omega_m, self.theta_a)
        return self.network.steady_state(u)


class DeepBarEstimator:
    """Rotor resistance and inductance at the slip frequency (seed 000 §III.B, ladder of Fig. 3).

    Parameters
    ----------
    params : InductionMachineParams
        Nominal machine (``Rr``, ``Llr`` the DC values at ``T_ref``; ``Lm``).
    ladder : LadderParams, optional
        Fitted ladder (default: the stored fit).
    rotor : DeepBarRotorParams, optional
        Bar shares of ``Rr`` and ``Llr``.
    f_max : float
        Slip frequencies are clipped to ``f_max`` [Hz] (the fit range; at start the
        simulated flux is zero and the slip term of (1d) is meaningless).
    """

    def __init__(self, params: InductionMachineParams, ladder: LadderParams | None = None,
                 rotor: DeepBarRotorParams | None = None, f_max: float = 100.0):
        if not isinstance(params, InductionMachineParams):
            raise ParameterError(f"DeepBarEstimator.params: must be InductionMachineParams, "
                                 f"got {type(params).__name__}")
        self.params = params
        self.f_max = _param_positive("DeepBarEstimator.f_max", f_max)
        self.rotor = DeepBarRotor(params.Rr, params.Llr, ladder, rotor, T_ref=params.T_ref)
        #: compiled parameters (drive_plant.im_kernels.DEEP_BAR_FIELDS)
        self.dbp = imk.deep_bar_parameters(self.rotor)

    def __call__(self, omega_r: float, theta_r: float | None = None) -> tuple[float, float]:
        """``(Rr [ohm], Lr [H])`` at the slip angular frequency ``omega_r`` [rad/s, electrical]
        and rotor temperature ``theta_r`` [degC] (None: ``T_ref``)."""
        omega_r = _finite("DeepBarEstimator.omega_r", omega_r)
        if theta_r is not None:
            theta_r = _finite("DeepBarEstimator.theta_r", theta_r)
        ep = np.array([0.0, 1.0, 1.0, 0.0, float(self.params.p), self.params.Lm, self.f_max, 0.0])
        theta = self.rotor.T_ref if theta_r is None else theta_r
        Rr, Lr = imk.deep_bar_estimate(omega_r, theta, ep, self.dbp, self.rotor._R_arr, self.rotor._L_arr)
        return Rr, Lr


class GlobalEstimator:
    """The global estimation scheme of seed 000 Fig. 5 (thermal + deep-bar models).

    Parameters
    ----------
    params : InductionMachineParams
        Nominal machine.
    thermal : bool
        Use the thermal model (False: the temperatures stay at their initial values, ``Rs``
        is the nominal value).
    deep_bar : bool
        Use the deep-bar model (False: ``Lr`` nominal, ``Rr`` the DC aluminium law at the
        rotor temperature -- nominal when the thermal model is off too).
    thermal_period : float
        Thermal step [s] (inputs averaged over it).
    deep_bar_period : float
        0 (default): the deep-bar model is evaluated on every call; > 0: every
        ``deep_bar_period`` seconds on the mean ``|omega_r|`` of the window.
    thermal_params, ladder, rotor, f_max
        Model parameters (defaults: ``ThermalParams()``, the stored ladder fit, 100 Hz).
    theta_s0, theta_r0, theta_a : float, optional
        Initial and ambient temperatures [degC] (default ambient ``thermal_params.T_ambient``).
    """

    def __init__(self, params: InductionMachineParams, thermal: bool = True, deep_bar: bool = True,
                 thermal_period: float = 1.0, deep_bar_period: float = 0.0,
                 thermal_params: ThermalParams | None = None, ladder: LadderParams | None = None,
                 rotor: DeepBarRotorParams | None = None, f_max: float = 100.0,
                 theta_s0: float | None = None, theta_r0: float | None = None,
                 theta_a: float | None = None):
        self.params = params
        self.use_thermal = bool(thermal)
        self.use_deep_bar = bool(deep_bar)
        self.thermal = ThermalEstimator(params, thermal_params, thermal_period, theta_s0,
                                        theta_r0, theta_a)
        self.deep_bar = DeepBarEstimator(params, ladder, rotor, f_max) if self.use_deep_bar else None
        self.deep_bar_period = _param_positive("GlobalEstimator.deep_bar_period", deep_bar_period,
                                               allow_zero=True)
        self._db_t = 0.0
        self._db_w = 0.0
        self.Lr = params.Lr
        self.Rr = params.Rr
        self.Rs = params.Rs
        if self.use_deep_bar:
            self.Rr, self.Lr = self.deep_bar(0.0, self.thermal.theta_r)
        self._refresh_thermal()
        self.last = self._update()
        #: compiled parameters (drive_plant.im_kernels.ESTIMATOR_FIELDS)
        self.ep = np.array([float(self.use_thermal), float(self.use_deep_bar), self.thermal.period,
                            self.thermal.theta_a, float(params.p), params.Lm,
                            self.deep_bar.f_max if self.deep_bar else 0.0, self.deep_bar_period])
        if self.deep_bar is not None:
            self._db = (self.deep_bar.dbp, self.deep_bar.rotor._R_arr, self.deep_bar.rotor._L_arr)
        else:
            self._db = (np.zeros(len(imk.DEEP_BAR_FIELDS)), np.zeros(1), np.zeros(0))

    def kernel_state(self) -> np.ndarray:
        """:data:`drive_plant.im_kernels.ESTIMATOR_STATE`."""
        xe = self.thermal.kernel_state()
        xe[8:11] = (self.Rs, self.Rr, self.Lr)
        xe[12:14] = (self._db_t, self._db_w)
        return xe

    def set_kernel_state(self, xe: np.ndarray) -> None:
        """Take the state back (:meth:`kernel_state`); :attr:`last` is rebuilt."""
        self.thermal.set_kernel_state(xe)
        self.Rs, self.Rr, self.Lr, _, self._db_t, self._db_w = xe[8:14].tolist()
        self.last = self._update()

    def kernel_parameters(self) -> tuple:
        """``(ep, tq, dbp, R, L)`` of :func:`drive_plant.im_kernels.global_estimator_step`."""
        return (self.ep, self.thermal.tq) + self._db

    @classmethod
    def from_mode(cls, params: InductionMachineParams, mode: str, **kwargs) -> "GlobalEstimator":
        """``mode`` one of ``global``, ``thermal``, ``deep_bar``, ``none`` (see :data:`ESTIMATOR_MODES`)."""
        if mode not in ESTIMATOR_MODES:
            raise ParameterError(f"estimator: must be one of {', '.join(ESTIMATOR_MODES)}, got {mode!r}")
        th, db = ESTIMATOR_MODES[mode]
        return cls(params, thermal=th, deep_bar=db, **kwargs)

    @property
    def mode(self) -> str:
        for name, flags in ESTIMATOR_MODES.items():
            if flags == (self.use_thermal, self.use_deep_bar):
                return name
        raise AssertionError("unreachable")

    def _refresh_thermal(self) -> None:
        if self.use_thermal:
            self.Rs = self.thermal.Rs
            if not self.use_deep_bar:
                self.Rr = self.thermal.Rr

    def _update(self) -> ParameterUpdate:
        return ParameterUpdate(Rs=self.Rs, Rr=self.Rr, Lr=self.Lr,
                               T_stator=self.thermal.theta_s, T_rotor=self.thermal.theta_r)

    def step(self, dt: float, i_d: float, i_q: float, imr: float, omega_mr: float,
             omega_m: float) -> ParameterUpdate:
        """One control period of the global estimator.

        Parameters
        ----------
        dt : float
            Control period [s], > 0.
        i_d, i_q : float
            Stator current in the rotor-flux frame [A].
        imr : float
            ``|i_mr|`` [A].
        omega_mr : float
            Rotor-flux (stator) angular frequency [rad/s, electrical].
        omega_m : float
            Mechanical speed [rad/s] (the controller's estimate).

        Returns
        -------
        ParameterUpdate
            ``Rs``, ``Rr``, ``Lr`` for the simulated motor over the next period, and the
            temperatures.
        """
        vals = []
        for n, v in (("dt", dt), ("i_d", i_d), ("i_q", i_q), ("imr", imr), ("omega_mr", omega_mr),
                     ("omega_m", omega_m)):
            vals.append(_finite(f"GlobalEstimator.{n}", v))
        if not vals[0] > 0.0:
            raise InputError(f"GlobalEstimator.dt: must be > 0 s, got {dt!r}")
        xe = self.kernel_state()
        imk.global_estimator_step(xe, *self.kernel_parameters(), *vals)
        self.set_kernel_state(xe)
        return self.last

    def describe(self) -> dict:
        """Configuration for the experiment description."""
        return {"mode": self.mode, "thermal": self.use_thermal, "deep_bar": self.use_deep_bar,
                "thermal_period": self.thermal.period, "deep_bar_period": self.deep_bar_period,
                "theta_ambient": self.thermal.theta_a,
                "thermal_params": self.thermal.thermal.to_mapping(),
                "ladder": self.deep_bar.rotor.ladder.to_mapping() if self.deep_bar else None,
                "deep_bar_rotor": self.deep_bar.rotor.rotor.to_mapping() if self.deep_bar else None,
                "f_max": self.deep_bar.f_max if self.deep_bar else None}

