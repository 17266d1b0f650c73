"""Validated parameter sets of the induction-motor rig beyond the T-circuit (seed 000).

Seed 000 (Durán et al. 2006, ``shared/seeds/000_5ea011426aee482d.txt``) adds two
lumped-parameter models to the machine of :class:`drive_core.machines.InductionMachineParams`:

* :class:`ThermalParams` - the two-node stator/rotor thermal network with ambient,
  balance equations (2), with Joule and iron losses and speed-dependent conductances
  ``G = G0 (1 + b omega_m)``;
* :class:`BoucherotBar` - the rotor-bar cross-section (width ``b(z)`` varying with the
  depth ``z``) whose analytical skin-effect solution, eq. (3), gives ``Rr(f)``, ``Lr(f)``
  per unit length;
* :class:`LadderParams` - the three-section pi ladder of Fig. 3 (six resistances, three
  inductances, per unit bar length) fitted to that solution with the weighted error (4);
* :class:`DeepBarRotorParams` - how the bar's per-unit-length impedance maps onto the
  referred rotor resistance and leakage inductance of the T-circuit.

All follow the :class:`drive_core.machines._Validated` pattern (``from_mapping`` with errors
naming the key, ``replace``, ``to_mapping``); the defaults describe the rig's 1 kW AEG
eAM 90SY 4Ex-class machine (``machines/aeg_eam90sy4.yaml``, ``docs/induction_machine.md``).
SI units throughout; temperatures in degC.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import ParameterError
from .machines import _param, _Validated

#: resistance temperature coefficient of annealed copper at 20 degC [1/K]
ALPHA_COPPER = 0.00393
#: resistance temperature coefficient of (cast) aluminium at 20 degC [1/K]
ALPHA_ALUMINIUM = 0.00403
#: permeability of free space [H/m]
MU0 = 4.0e-7 * 3.141592653589793


@dataclass(frozen=True)
class ThermalParams(_Validated):
    """Two-node stator/rotor thermal network with ambient (seed 000, eq. (2)).

    .. math::

        C_s \\dot\\theta_s &= P_s - G_s(\\theta_s-\\theta_a) - G_{sr}(\\theta_s-\\theta_r) \\\\
        C_r \\dot\\theta_r &= P_r - G_r(\\theta_r-\\theta_a) - G_{sr}(\\theta_r-\\theta_s) \\\\
        G_x &= G_{x0}\\,(1 + b_x\\,|\\omega_m|) \\\\
        P_s &= \\tfrac32 R_s(\\theta_s)|i_s|^2 + k_{Hs}\\,\\omega_s + k_{Fs}\\,\\omega_s^2,\\quad
        P_r = \\tfrac32 R_r(\\theta_r)|i_r|^2 + k_{Hr}\\,\\omega_r + k_{Fr}\\,\\omega_r^2

    with ``omega_s`` the stator and ``omega_r`` the slip (rotor-current) angular
    frequencies [rad/s] and ``R(theta) = R_ref (1 + alpha (theta - T_ref))``.

    Defaults: a 1 kW, 90-frame TEFC machine (about 12 kg): stator core, winding and frame
    ``C_s = 3600 J/K``, rotor ``C_r = 900 J/K``; the frame to ambient conductance triples
    from standstill to rated speed (shaft fan, ``b_s``); 45 W stator iron loss at 50 Hz
    (60 % hysteresis). They give ~70 K stator rise at rated load after 4000 s
    (``docs/induction_machine.md``).
    """

    C_s: float = _param("J/K", ">0", "stator thermal capacitance (core, winding, frame)", 3600.0)
    C_r: float = _param("J/K", ">0", "rotor thermal capacitance (core, cage, shaft)", 900.0)
    G_s0: float = _param("W/K", ">0", "stator-ambient conductance at standstill", 1.05)
    G_r0: float = _param("W/K", ">=0", "rotor-ambient conductance at standstill (shaft, bearings)", 0.25)
    G_sr0: float = _param("W/K", ">0", "stator-rotor conductance at standstill (air gap)", 1.2)
    b_s: float = _param("s/rad", ">=0", "speed coefficient of G_s (fan convection)", 0.0134)
    b_r: float = _param("s/rad", ">=0", "speed coefficient of G_r", 0.0067)
    b_sr: float = _param("s/rad", ">=0", "speed coefficient of G_sr (air-gap convection)", 0.0067)
    k_Hs: float = _param("W s/rad", ">=0", "stator hysteresis loss coefficient (P = k_Hs omega_s)", 0.086)
    k_Fs: float = _param("W s^2/rad^2", ">=0", "stator eddy-current loss coefficient (P = k_Fs omega_s^2)", 1.82e-4)
    k_Hr: float = _param("W s/rad", ">=0", "rotor hysteresis loss coefficient (P = k_Hr omega_r)", 0.034)
    k_Fr: float = _param("W s^2/rad^2", ">=0", "rotor eddy-current loss coefficient (P = k_Fr omega_r^2)", 7.3e-5)
    alpha_s: float = _param("1/K", ">=0", "stator winding resistance temperature coefficient (copper)", ALPHA_COPPER)
    alpha_r: float = _param("1/K", ">=0", "rotor cage resistance temperature coefficient (aluminium)", ALPHA_ALUMINIUM)
    T_ref: float = _param("degC", "any", "temperature at which the resistances are given", 20.0)
    T_ambient: float = _param("degC", "any", "default ambient temperature", 20.0)

    def conductances(self, omega_m: float) -> tuple[float, float, float]:
        """``(G_s, G_r, G_sr)`` [W/K] at the speed ``omega_m`` [rad/s], ``G0 (1 + b |omega_m|)``."""
        w = abs(omega_m)
        return (self.G_s0 * (1.0 + self.b_s * w), self.G_r0 * (1.0 + self.b_r * w),
                self.G_sr0 * (1.0 + self.b_sr * w))


@dataclass(frozen=True)
class BoucherotBar(_Validated):
    """Boucherot-type (double-cage-like) rotor bar: width ``b(z)`` varying with depth.

    From the air gap down (``z = 0`` at the top of the bar): a top bar of width ``b_top``
    and height ``h_top``, a neck ``b_neck`` x ``h_neck``, then a trapezoidal bottom bar from
    ``b_bottom_upper`` to ``b_bottom_lower`` over ``h_bottom``. The slot is filled by the
    cast cage, so the slot width equals ``b(z)``. Defaults: a 90-frame rotor with 28 bars
    (slot pitch ~9 mm), cast aluminium of 57 % IACS.
    """

    b_top: float = _param("m", ">0", "top (starting) bar width", 3.0e-3)
    h_top: float = _param("m", ">0", "top bar height", 3.0e-3)
    b_neck: float = _param("m", ">0", "neck width", 1.0e-3)
    h_neck: float = _param("m", ">=0", "neck height", 2.0e-3)
    b_bottom_upper: float = _param("m", ">0", "bottom (running) bar width at its top", 4.0e-3)
    b_bottom_lower: float = _param("m", ">0", "bottom bar width at the slot bottom", 2.5e-3)
    h_bottom: float = _param("m", ">0", "bottom bar height", 9.0e-3)
    sigma_ref: float = _param("S/m", ">0", "bar conductivity at T_ref", 3.3e7)
    alpha: float = _param("1/K", ">=0", "resistivity temperature coefficient", ALPHA_ALUMINIUM)
    T_ref: float = _param("degC", "any", "temperature of sigma_ref", 20.0)

    @property
    def depth(self) -> float:
        """Total bar depth [m]."""
        return self.h_top + self.h_neck + self.h_bottom

    def width(self, z):
        """Bar width ``b(z)`` [m] at depth ``z`` [m] from the top (numpy array or float)."""
        import numpy as np

        z = np.asarray(z, dtype=float)
        z1 = self.h_top
        z2 = z1 + self.h_neck
        frac = np.clip((z - z2) / self.h_bottom, 0.0, 1.0)
        bottom = self.b_bottom_upper + (self.b_bottom_lower - self.b_bottom_upper) * frac
        return np.where(z < z1, self.b_top, np.where(z < z2, self.b_neck, bottom))

    @property
    def area(self) -> float:
        """Cross-section area [m^2]."""
        return (self.b_top * self.h_top + self.b_neck * self.h_neck
                + 0.5 * (self.b_bottom_upper + self.b_bottom_lower) * self.h_bottom)

    def sigma(self, theta: float) -> float:
        """Conductivity [S/m] at ``theta`` [degC]: ``sigma_ref / (1 + alpha (theta - T_ref))``."""
        k = 1.0 + self.alpha * (theta - self.T_ref)
        if not k > 0.0:
            raise ParameterError(f"BoucherotBar.sigma: temperature {theta!r} degC gives a "
                                 f"non-positive resistivity factor {k!r}")
        return self.sigma_ref / k


@dataclass(frozen=True)
class LadderParams(_Validated):
    """Three-section pi ladder of seed 000 Fig. 3, per unit bar length, at ``T_ref``.

    Section ``k`` (1 = top, next to the air gap) is a pi: shunt ``R{k}a`` - series ``L{k}`` -
    shunt ``R{k}b``; the sections are cascaded from the bar's top (the port) to its bottom::

        port o--+------L1------+--+------L2------+--+------L3------+
                R1a           R1b R2a           R2b R3a           R3b
        ret  o--+--------------+--+--------------+--+--------------+

    Defaults: the Nelder-Mead fit (eq. (4), ``cr = 2``, ``cl = 2.5``, ``Prl = 100``) to the
    default :class:`BoucherotBar` at 20 degC over 0.5-100 Hz
    (:func:`drive_plant.deep_bar.fit_ladder`; ``tests/unit/test_deep_bar.py`` refits).
    """

    R1a: float = _param("ohm/m", ">0", "section 1 shunt resistance, port side", 1.148183e-02)
    R1b: float = _param("ohm/m", ">0", "section 1 shunt resistance, far side", 6.599105e-03)
    R2a: float = _param("ohm/m", ">0", "section 2 shunt resistance, port side", 8.984082e-03)
    R2b: float = _param("ohm/m", ">0", "section 2 shunt resistance, far side", 2.962198e-03)
    R3a: float = _param("ohm/m", ">0", "section 3 shunt resistance, port side", 2.609562e-03)
    R3b: float = _param("ohm/m", ">0", "section 3 shunt resistance, far side", 3.883208e-03)
    L1: float = _param("H/m", ">0", "section 1 series inductance", 9.865760e-07)
    L2: float = _param("H/m", ">0", "section 2 series inductance", 3.747451e-06)
    L3: float = _param("H/m", ">0", "section 3 series inductance", 2.799595e-07)
    T_ref: float = _param("degC", "any", "temperature of the resistances", 20.0)

    @property
    def resistances(self) -> tuple[float, ...]:
        return (self.R1a, self.R1b, self.R2a, self.R2b, self.R3a, self.R3b)

    @property
    def inductances(self) -> tuple[float, ...]:
        return (self.L1, self.L2, self.L3)


@dataclass(frozen=True)
class DeepBarRotorParams(_Validated):
    """Mapping of the bar impedance onto the T-circuit rotor branch.

    ``Rr(f, theta) = Rr_ref [ (1 - share_R) k_theta + share_R R_bar(f, theta) / R_bar(0, T_ref) ]``,
    ``Llr(f) = Llr_ref [ (1 - share_L) + share_L L_bar(f, theta) / L_bar(0) ]``:
    the end rings (share ``1 - share_R`` of the DC rotor resistance, same alloy) and the
    end-winding, zig-zag and skew leakage (share ``1 - share_L`` of ``Llr``) do not see the
    slot's current displacement. ``Rr_ref``/``Llr_ref`` are the machine file's ``Rr``/``Llr``
    (the DC values at ``T_ref``).
    """

    share_R: float = _param("-", ">0", "share of the DC rotor resistance in the bars (vs end rings)", 0.75)
    share_L: float = _param("-", ">0", "share of the rotor leakage inductance in the slots", 0.55)

    def _check_relations(self, section: str) -> None:
        for name in ("share_R", "share_L"):
            if getattr(self, name) > 1.0:
                raise ParameterError(f"{section}.{name}: must be <= 1, got {getattr(self, name)!r}")
