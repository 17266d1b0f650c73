"""Step-response metrics of recorded signals and of transfer-function predictions.

Pure module (numpy, scipy; no rclpy).

Definitions (``y`` normalised as ``z = (y - y0) / (y_final - y0)``, so every step rises
from 0 to 1 whatever its sign; times are measured from the step instant ``t_step``):

* **initial value** ``y0``: mean of the samples before ``t_step`` (else the first sample);
* **final (steady-state) value**: mean of the last ``final_window`` fraction (default 10 %)
  of the samples after the step: a mean over many samples, so measurement noise averages
  out; ``steady_state_error = reference - final_value`` when a reference is given;
* **rise time** (10-90 %): ``t90 - t10`` with ``t90`` the first crossing of 0.9 and ``t10``
  the *last* crossing of 0.1 before ``t90`` (a noise spike above 10 % early on does not
  start the clock); crossings are linearly interpolated between samples;
* **delay time** ``t_d``: first crossing of 0.5 (the textbook "delay time");
* **dead time**: first time ``|z|`` leaves the noise band around the initial value
  (``max(settling_band, 4 sigma/|step|)``, sigma = noise standard deviation estimated in
  the final window): the transport delay before anything happens;
* **overshoot** [%]: ``100 * (max z - 1)``, 0 if the response never exceeds its final
  value; **peak value/time** where that maximum is;
* **settling time**: time after which ``|z - 1|`` stays within ``settling_band`` (2 % by
  default) until the end of the record; NaN and ``settled = False`` if the last sample is
  still outside.

Noise: ``noise_std`` is reported; an overshoot below about ``2 noise_std/|step|`` is not
significant. ``smooth=N`` applies a centred N-sample moving average before the crossing,
peak and settling detection (the initial and final values always use the raw samples).
A settling band narrower than the noise makes the settling time that of the noise, not
of the drive: smooth, or widen the band.

The seed's eq. (3) ``Omega/V_a = Kt / (J L s^2 + (J R + B L) s + (B R + Ke Kt))`` is
:func:`seed002_transfer_function`; with the seed's literal values ``omega_n`` is about
709 rad/s and ``zeta`` about 0.41, so its own model predicts a rise time of about 2 ms.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

import numpy as np

from drive_core.errors import InputError, ParameterError

__all__ = ["StepMetrics", "step_metrics", "transfer_function_step", "transfer_function_metrics",
           "seed002_transfer_function", "pid_transfer_function", "second_order_parameters"]


@dataclasses.dataclass(frozen=True)
class StepMetrics:
    """Step-response metrics; times in seconds from the step, values in signal units."""

    t_step: float
    initial_value: float
    final_value: float
    step_size: float
    reference: float | None
    steady_state_error: float | None
    rise_time: float
    t10: float
    t90: float
    delay_time: float
    dead_time: float
    settling_time: float
    settling_band: float
    settled: bool
    overshoot_percent: float
    peak_value: float
    peak_time: float
    noise_std: float

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (JSON/YAML ready; NaN stays NaN)."""
        return dataclasses.asdict(self)

    def summary(self, unit: str = "") -> str:
        """One line: rise, settling, overshoot, final value."""
        u = f" {unit}" if unit else ""

        def ms(x: float) -> str:
            return "n/a" if not math.isfinite(x) else f"{x * 1e3:.4g} ms"

        return (f"rise {ms(self.rise_time)}, settling ({self.settling_band * 100:g} %) "
                f"{ms(self.settling_time)}, overshoot {self.overshoot_percent:.3g} %, "
                f"final {self.final_value:.6g}{u}")


def _as_arrays(t, y) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    if t.shape != y.shape:
        raise InputError(f"step_metrics: t and y differ in length ({len(t)} vs {len(y)})")
    if len(t) < 3:
        raise InputError(f"step_metrics: need at least 3 samples, got {len(t)}")
    if not np.isfinite(t).all():
        raise InputError("step_metrics: t contains NaN or inf")
    if not (np.diff(t) > 0).all():
        raise InputError("step_metrics: t must be strictly increasing")
    if not np.isfinite(y).all():
        i = int(np.argmax(~np.isfinite(y)))
        raise InputError(f"step_metrics: y is not finite at sample {i} (t = {t[i]!r})")
    return t, y


def _moving_average(z: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return z
    from scipy.ndimage import uniform_filter1d

    return uniform_filter1d(z, size=int(n), mode="nearest")


def _first_up(t: np.ndarray, z: np.ndarray, level: float, start: int = 0) -> tuple[float, int]:
    """Interpolated time of the first sample index >= start with z >= level (nan, -1 if none)."""
    above = np.flatnonzero(z[start:] >= level)
    if not len(above):
        return math.nan, -1
    i = start + int(above[0])
    if i == 0 or z[i - 1] >= level:
        return float(t[i]), i
    z0, z1 = z[i - 1], z[i]
    return float(t[i - 1] + (level - z0) / (z1 - z0) * (t[i] - t[i - 1])), i


def _last_up_before(t: np.ndarray, z: np.ndarray, level: float, stop: int) -> float:
    """Interpolated time of the last upward crossing of ``level`` at or before index ``stop``."""
    below = np.flatnonzero(z[: stop + 1] < level)
    if not len(below):
        return float(t[0])
    i = int(below[-1])  # z[i] < level <= z[i+1]
    if i + 1 > stop:
        return float(t[stop])
    z0, z1 = z[i], z[i + 1]
    return float(t[i] + (level - z0) / (z1 - z0) * (t[i + 1] - t[i]))


def step_metrics(t, y, *, t_step: float | None = None, reference: float | None = None,
                 initial: float | None = None, final: float | None = None,
                 settling_band: float = 0.02, final_window: float = 0.1,
                 smooth: int | None = None) -> StepMetrics:
    """Step-response metrics of a recorded (possibly noisy) signal.

    Parameters
    ----------
    t, y : array_like
        Sample times [s] (strictly increasing) and values.
    t_step : float, optional
        Time of the step [s]; default ``t[0]``.
    reference : float, optional
        Commanded final value; gives ``steady_state_error = reference - final_value``.
    initial, final : float, optional
        Override the estimated initial / final values (e.g. the exact DC gain of a
        transfer function).
    settling_band : float
        Settling band as a fraction of the step size (0.02 = 2 %).
    final_window : float
        Fraction of the post-step samples, at the end, averaged for the final value.
    smooth : int, optional
        Centred moving-average window [samples] applied before crossing, peak and
        settling detection.

    Returns
    -------
    StepMetrics
        Metrics that cannot be determined (the signal never reaches 90 %, never settles)
        are NaN.

    Raises
    ------
    InputError
        Malformed input, or no step (final and initial values equal to within the noise).
    """
    t, y = _as_arrays(t, y)
    if not 0 < settling_band < 1:
        raise InputError(f"step_metrics: settling_band must be in (0, 1), got {settling_band!r}")
    if not 0 < final_window <= 1:
        raise InputError(f"step_metrics: final_window must be in (0, 1], got {final_window!r}")
    t0 = float(t[0]) if t_step is None else float(t_step)
    post = t >= t0
    if post.sum() < 3:
        raise InputError(f"step_metrics: fewer than 3 samples after t_step = {t0!r}")
    pre_y = y[~post]
    tp, yp = t[post], y[post]
    n_final = max(1, int(math.ceil(final_window * len(yp))))
    tail = yp[-n_final:]
    noise = float(np.std(tail, ddof=1)) if len(tail) > 1 else 0.0
    y0 = float(initial) if initial is not None else (float(np.mean(pre_y)) if len(pre_y) else float(yp[0]))
    yf = float(final) if final is not None else float(np.mean(tail))
    step = yf - y0
    scale = max(abs(y0), abs(yf), 1e-300)
    if abs(step) <= 1e-12 * scale or (final is None and abs(step) <= 3 * noise / math.sqrt(len(tail))
                                      and abs(step) <= 3 * noise):
        raise InputError(f"step_metrics: no step to measure (initial {y0:.6g}, final {yf:.6g}, "
                         f"noise std {noise:.3g})")
    z_raw = (yp - y0) / step
    z = _moving_average(z_raw, smooth or 1)
    rel = tp - t0

    t90, i90 = _first_up(rel, z, 0.9)
    if i90 >= 0:
        t10 = _last_up_before(rel, z, 0.1, i90)
        rise = t90 - t10
    else:
        t10 = _first_up(rel, z, 0.1)[0]
        rise = math.nan
    t50 = _first_up(rel, z, 0.5)[0]
    band_dead = max(settling_band, 4 * noise / abs(step))
    dead = _first_up(rel, np.abs(z), band_dead)[0]

    ipk = int(np.argmax(z))
    peak_z = float(z[ipk])
    overshoot = max(0.0, (peak_z - 1.0) * 100.0)
    peak_value = y0 + peak_z * step

    outside = np.flatnonzero(np.abs(z - 1.0) > settling_band)
    if not len(outside):
        settling, settled = 0.0, True
    elif outside[-1] == len(z) - 1:
        settling, settled = math.nan, False
    else:
        i = int(outside[-1])
        # interpolate where |z - 1| enters the band between samples i and i+1
        d0, d1 = abs(z[i] - 1.0), abs(z[i + 1] - 1.0)
        frac = (d0 - settling_band) / (d0 - d1) if d0 != d1 else 1.0
        settling, settled = float(rel[i] + min(max(frac, 0.0), 1.0) * (rel[i + 1] - rel[i])), True

    ref = None if reference is None else float(reference)
    return StepMetrics(
        t_step=t0, initial_value=y0, final_value=yf, step_size=step, reference=ref,
        steady_state_error=None if ref is None else ref - yf,
        rise_time=rise, t10=t10, t90=t90, delay_time=t50, dead_time=dead,
        settling_time=settling, settling_band=float(settling_band), settled=settled,
        overshoot_percent=overshoot, peak_value=peak_value, peak_time=float(rel[ipk]),
        noise_std=noise)


# ---------------------------------------------------------------------------------------
# transfer functions
# ---------------------------------------------------------------------------------------

def _poly(p, what: str) -> np.ndarray:
    a = np.atleast_1d(np.asarray(p, dtype=np.float64))
    if a.ndim != 1 or not len(a) or not np.isfinite(a).all():
        raise InputError(f"{what}: polynomial coefficients must be a finite 1-D sequence, got {p!r}")
    a = np.trim_zeros(a, "f")
    if not len(a):
        raise InputError(f"{what}: polynomial is zero")
    return a


def transfer_function_step(num, den, t_end: float, n: int = 20001,
                           amplitude: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Step response of ``num(s)/den(s)`` (coefficients highest power first).

    Returns
    -------
    t, y : numpy.ndarray
        ``n`` points on ``[0, t_end]``; ``y`` for a step of ``amplitude`` at ``t = 0``.
    """
    from scipy import signal

    num, den = _poly(num, "numerator"), _poly(den, "denominator")
    if len(num) > len(den):
        raise InputError("transfer function is improper (numerator degree > denominator degree)")
    if not t_end > 0:
        raise InputError(f"t_end must be > 0, got {t_end!r}")
    t = np.linspace(0.0, float(t_end), int(n))
    _, y = signal.step(signal.lti(num, den), T=t)
    return t, amplitude * np.asarray(y, dtype=np.float64)


def transfer_function_metrics(num, den, t_end: float, *, n: int = 20001,
                              settling_band: float = 0.02, amplitude: float = 1.0,
                              reference: float | None = None) -> StepMetrics:
    """Step metrics predicted by a transfer function (see :func:`step_metrics`).

    The final value is the exact DC gain ``num(0)/den(0)`` times ``amplitude`` when all
    poles are in the left half plane. For a closed loop pass ``reference=amplitude`` to
    get the loop's steady-state error (0 with integral action). Choose ``t_end`` several settling times
    long: the settling time is NaN if the response has not settled by ``t_end``.

    Raises
    ------
    InputError
        Improper or unstable transfer function, bad ``t_end``.
    """
    num_a, den_a = _poly(num, "numerator"), _poly(den, "denominator")
    poles = np.roots(den_a)
    if len(poles) and not (poles.real < 0).all():
        raise InputError(f"transfer function is not stable (poles {np.round(poles, 6).tolist()}); "
                         f"a step response has no final value")
    t, y = transfer_function_step(num_a, den_a, t_end, n, amplitude)
    dc = float(num_a[-1] / den_a[-1]) if den_a[-1] != 0 else math.nan
    m = step_metrics(t, y, t_step=0.0, initial=0.0, final=amplitude * dc,
                     reference=reference, settling_band=settling_band)
    return dataclasses.replace(m, noise_std=0.0)


def _gain(gains: Any, *names: str, default: float | None = None) -> float:
    for name in names:
        if isinstance(gains, Mapping):
            if name in gains and gains[name] is not None:
                return float(gains[name])
        elif getattr(gains, name, None) is not None:
            return float(getattr(gains, name))
    if default is None:
        raise ParameterError(f"controller gains: missing {names[0]}")
    return default


def pid_transfer_function(Kp: float, Ki: float = 0.0, Kd: float = 0.0,
                          Tf: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``C(s) = Kp + Ki/s + Kd s/(Tf s + 1)`` as ``(num, den)``, highest power first."""
    for name, v in (("Kp", Kp), ("Ki", Ki), ("Kd", Kd), ("Tf", Tf)):
        if not math.isfinite(v):
            raise ParameterError(f"controller gains: {name} must be finite, got {v!r}")
    if Tf < 0:
        raise ParameterError(f"controller gains: Tf must be >= 0 [s], got {Tf!r}")
    if Tf > 0:
        # (Kp s (Tf s + 1) + Ki (Tf s + 1) + Kd s^2) / (s (Tf s + 1))
        num = np.array([Kp * Tf + Kd, Kp + Ki * Tf, Ki])
        den = np.array([Tf, 1.0, 0.0])
    else:
        num = np.array([Kd, Kp, Ki])
        den = np.array([1.0, 0.0])
    if Ki == 0.0:  # no pole at the origin: cancel the common factor s
        num, den = num[:-1], den[:-1]
    return np.trim_zeros(num, "f") if np.any(num) else np.array([0.0]), den


def seed002_transfer_function(params, kind: str = "open",
                              gains: Mapping[str, float] | Any | None = None
                              ) -> tuple[np.ndarray, np.ndarray]:
    """Seed 002's speed transfer function, open (eq. (3)) or closed loop.

    Open loop: ``Omega/V_a = Kt / (J L s^2 + (J R + B L) s + (B R + Ke Kt))``.
    Closed loop (``kind="closed"``): the PID ``C(s) = Kp + Ki/s + Kd s/(Tf s + 1)`` acting
    on the speed error and driving ``V_a``, unity speed feedback:
    ``Omega/Omega* = C G / (1 + C G)``. Friction other than viscous, the converter's
    voltage limit and the current limit are not in this linear model.

    Parameters
    ----------
    params : drive_core.machines.DCMachineParams
        (or any object with ``R, L, Ke, Kt, J, B``).
    kind : {"open", "closed"}
    gains : mapping or object, optional
        ``Kp`` [V s/rad], ``Ki`` [V/rad], ``Kd`` [V s^2/rad], ``Tf`` [s] (``T_f`` also
        accepted; missing ``Ki``/``Kd``/``Tf`` = 0). Required for ``kind="closed"``.

    Returns
    -------
    num, den : numpy.ndarray
        Polynomial coefficients in ``s``, highest power first.
    """
    R, L, Ke, Kt, J, B = (float(getattr(params, k)) for k in ("R", "L", "Ke", "Kt", "J", "B"))
    num_g = np.array([Kt])
    den_g = np.array([J * L, J * R + B * L, B * R + Ke * Kt])
    if kind == "open":
        return num_g, den_g
    if kind != "closed":
        raise ParameterError(f"kind must be 'open' or 'closed', got {kind!r}")
    if gains is None:
        raise ParameterError("closed-loop transfer function needs the controller gains (Kp, Ki, Kd, Tf)")
    num_c, den_c = pid_transfer_function(
        _gain(gains, "Kp"), _gain(gains, "Ki", default=0.0), _gain(gains, "Kd", default=0.0),
        _gain(gains, "Tf", "T_f", default=0.0))
    ol_num = np.polymul(num_c, num_g)
    ol_den = np.polymul(den_c, den_g)
    return np.trim_zeros(ol_num, "f"), np.polyadd(ol_den, ol_num)


def second_order_parameters(num, den) -> dict[str, float]:
    """``omega_n`` [rad/s], ``zeta`` and DC gain of ``num / (a2 s^2 + a1 s + a0)``.

    With them the analytic step metrics of an underdamped second-order system follow:
    overshoot ``exp(-zeta pi / sqrt(1 - zeta^2))``, peak time
    ``pi / (omega_n sqrt(1 - zeta^2))``.
    """
    num_a, den_a = _poly(num, "numerator"), _poly(den, "denominator")
    if len(den_a) != 3:
        raise InputError(f"not a second-order denominator: {den_a.tolist()}")
    a2, a1, a0 = den_a
    if a2 * a0 <= 0:
        raise InputError("second-order denominator without a pair of stable poles")
    wn = float(math.sqrt(a0 / a2))
    zeta = float(a1 / (2.0 * math.sqrt(a0 * a2)))
    out = {"omega_n": wn, "zeta": zeta, "dc_gain": float(num_a[-1] / a0)}
    if 0 < zeta < 1:
        out["overshoot_percent"] = 100.0 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
        out["peak_time"] = math.pi / (wn * math.sqrt(1 - zeta ** 2))
    return out
