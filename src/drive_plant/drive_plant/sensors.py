"""Sensor models: current ADC and incremental encoder (deterministic given the RNG).

**Current ADC.** The analogue value is ``x = gain * i_a + offset + noise``, ``noise ~
N(0, current_noise^2)`` drawn from the :class:`numpy.random.Generator` passed in; it is
clipped to ``+-adc_range`` and quantised by a bipolar (two's-complement) ADC of ``adc_bits``
bits spanning the full range ``2 adc_range``:

.. math::

    q = \\frac{2\\,r}{2^{n}}, \\qquad
    \\hat\\imath = q\\,\\operatorname{clip}\\big(\\operatorname{round}(x/q),
        -2^{n-1}, 2^{n-1}-1\\big)

so zero is a code, the readings lie in ``[-adc_range, adc_range - q]`` and the resolution
(one LSB) is ``q`` (20 A, 12 bit: 9.77 mA).

**Incremental encoder.** ``cpr`` counts per revolution (after quadrature). The count is
``floor(theta_m cpr / 2 pi)`` (unwrapped, so negative angles count down through -1, -2 ...),
the measured angle is ``count * 2 pi / cpr`` (resolution ``2 pi / cpr``; 4096 counts:
1.53 mrad), always at or below the true angle by less than one count. The speed is the
counted-angle difference over a sliding window of ``N = max(1, round(speed_window / dt))``
sample periods, ``omega = (theta_k - theta_{k-N}) / (N dt)``, from a ring buffer of the last
``N + 1`` counts. Its resolution is one count per window, ``2 pi / (cpr N dt)``
(4096 counts, 1 ms: 1.534 rad/s); it lags the true speed by half a window. Before the
window has filled, the difference over the samples there are is used (the first sample,
with no history, reads 0 rad/s).

Both conversions are compiled once (:func:`drive_plant.plant_kernels.adc_sample`,
:func:`~drive_plant.plant_kernels.encoder_sample`; the fused composed run calls the same
kernels); the classes here validate, draw the noise and hold the ring buffer.
"""

from __future__ import annotations

import math

import numpy as np

from drive_core.errors import InputError, ParameterError
from drive_core.machines import SensorParams

from .plant_kernels import adc_sample, encoder_count, encoder_sample

TWO_PI = 2.0 * math.pi

# standard normals drawn from the generator at a time (block draws keep the per-sample cost
# low; the sequence is still fully determined by the seed)
_NOISE_BLOCK = 1024


class CurrentADC:
    """Armature current sensor + ADC (gain, offset, gaussian noise, clipping, quantisation).

    Parameters
    ----------
    params : SensorParams
        ``current_gain`` [-], ``current_offset`` [A], ``current_noise`` [A, std],
        ``adc_range`` [A], ``adc_bits`` [bit].
    rng : numpy.random.Generator
        Source of the noise (owned by the caller, seeded).
    """

    def __init__(self, params: SensorParams, rng: np.random.Generator):
        if not isinstance(params, SensorParams):
            raise ParameterError(f"sensors: expected SensorParams, got {type(params).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise ParameterError(f"sensors: rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.params = params
        self.rng = rng
        self.gain = params.current_gain
        self.offset = params.current_offset
        self.noise = params.current_noise
        self.range = params.adc_range
        #: one LSB [A]
        self.lsb = 2.0 * params.adc_range / 2 ** params.adc_bits
        self._code_min = -(2 ** (params.adc_bits - 1))
        self._code_max = 2 ** (params.adc_bits - 1) - 1
        #: parameter vector of the compiled conversion (plant_kernels.ADC_FIELDS)
        self.pa = np.array([self.gain, self.offset, self.noise, self.range, self.lsb,
                            self._code_min, self._code_max], dtype=np.float64)
        self._block = np.empty(0)
        self._pos = 0

    @property
    def resolution(self) -> float:
        """Quantisation step [A] (``2 adc_range / 2^adc_bits``)."""
        return self.lsb

    def _normal(self) -> float:
        if self._pos >= len(self._block):
            self._block = self.rng.standard_normal(_NOISE_BLOCK)
            self._pos = 0
        z = float(self._block[self._pos])
        self._pos += 1
        return z

    def normals(self, m: int) -> np.ndarray:
        """The next ``m`` standard normals of this ADC's noise stream (as ``m`` calls of
        :meth:`sample` would draw them), for a caller that converts ``m`` samples at once
        (:mod:`drive_rig.fused`); zeros, and nothing drawn, when ``current_noise`` is 0.

        The generator is consumed in the same blocks of ``_NOISE_BLOCK`` normals whichever
        way the samples are taken, so the sequence depends only on the seed.
        """
        out = np.zeros(m)
        if not self.noise:
            return out
        filled = 0
        while filled < m:
            if self._pos >= len(self._block):
                self._block = self.rng.standard_normal(_NOISE_BLOCK)
                self._pos = 0
            take = min(m - filled, len(self._block) - self._pos)
            out[filled:filled + take] = self._block[self._pos:self._pos + take]
            self._pos += take
            filled += take
        return out

    def sample(self, i_a: float) -> float:
        """One conversion of the true current ``i_a`` [A]; returns the reading [A].

        Draws one standard normal from the generator when ``current_noise > 0``.
        """
        if not math.isfinite(i_a):
            raise InputError(f"sensors.CurrentADC: current must be finite, got {i_a!r}")
        return adc_sample(float(i_a), self._normal() if self.noise else 0.0, self.pa)


class IncrementalEncoder:
    """Incremental encoder: quantised unwrapped angle and windowed speed.

    Parameters
    ----------
    params : SensorParams
        ``encoder_cpr`` [counts/rev], ``speed_window`` [s].
    dt : float
        Sample period [s] (one :meth:`sample` call per period).
    """

    def __init__(self, params: SensorParams, dt: float):
        if not isinstance(params, SensorParams):
            raise ParameterError(f"sensors: expected SensorParams, got {type(params).__name__}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise ParameterError(f"sensors.IncrementalEncoder: dt must be finite and > 0 s, got {dt!r}")
        self.params = params
        self.cpr = params.encoder_cpr
        self.dt = float(dt)
        #: number of sample periods in the speed window
        self.window = max(1, round(params.speed_window / dt))
        self._counts_per_rad = params.encoder_cpr / TWO_PI
        self._rad_per_count = TWO_PI / params.encoder_cpr
        #: parameter vector of the compiled sampler (plant_kernels.ENCODER_FIELDS)
        self.pe = np.array([self._counts_per_rad, self._rad_per_count, self.dt], dtype=np.float64)
        #: ring buffer of the last ``window + 1`` counts and its ``[filled, head]``
        self.hist = np.zeros(self.window + 1, dtype=np.int64)
        self.ring = np.zeros(2, dtype=np.int64)

    @property
    def angle_resolution(self) -> float:
        """One count [rad] (``2 pi / cpr``)."""
        return self._rad_per_count

    @property
    def speed_resolution(self) -> float:
        """One count per full window [rad/s] (``2 pi / (cpr N dt)``)."""
        return self._rad_per_count / (self.window * self.dt)

    def count(self, theta_m: float) -> int:
        """Counter value for the true angle ``theta_m`` [rad]: ``floor(theta cpr / 2 pi)``."""
        if not math.isfinite(theta_m):
            raise InputError(f"sensors.IncrementalEncoder: angle must be finite, got {theta_m!r}")
        return encoder_count(float(theta_m), self._counts_per_rad)

    def angle(self, theta_m: float) -> float:
        """Measured (counted) angle [rad] for the true angle ``theta_m`` [rad]."""
        return self.count(theta_m) * self._rad_per_count

    def sample(self, theta_m: float) -> tuple[float, float]:
        """Record one sample at the true angle ``theta_m`` [rad].

        Returns
        -------
        tuple of float
            ``(measured angle [rad], measured speed [rad/s])``.
        """
        if not math.isfinite(theta_m):
            raise InputError(f"sensors.IncrementalEncoder: angle must be finite, got {theta_m!r}")
        return encoder_sample(float(theta_m), self.hist, self.ring, self.pe)
