"""PMSM parameters beyond the contract keys: flux harmonics, cogging, thermal model.

The machine file (``drive_core/machines/grcar_pmac.yaml``) carries only the contract's keys
(:class:`~drive_core.machines.PMSMParams`), because the loader refuses unknown keys and the
file doubles as a recording's sidecar. The non-ideal effects of the Grčar et al. rig
(``shared/seeds/003_9c6dc002921d882c.txt``) are typed and validated here, in the same
``_Validated`` style, and grouped in :class:`PMSMExtras`. :data:`GRCAR_PMAC_EXTRAS` holds the
paper's values (its eq. (24) injection: Ψ6 = 0.004 Vs, Ψ12 = 0.002 Vs) and the rig's
assumptions (cogging, thermal data), documented in ``docs/pmsm.md``.

Two forms of the flux harmonics (the paper's eq. (4) lost its signs in the extract)
--------------------------------------------------------------------------------------
*Flux-linkage form* (what the magnets link with the d/q windings, rotor frame, amplitude-
invariant Park transform, d axis on the magnet, ``theta_e = p theta_m``)::

    psi_md(theta_e) = psi_pm + psi_d6 cos(6 theta_e) + psi_d12 cos(12 theta_e)
    psi_mq(theta_e) =          psi_q6 sin(6 theta_e) + psi_q12 sin(12 theta_e)

*EMF form* (the paper's Ψd, Ψq of eq. (4): the back-EMF divided by ``omega_e``)::

    e_d = omega_e Psi_d(theta_e),   e_q = omega_e Psi_q(theta_e)
    Psi_d = psi_md' - psi_mq = Psi_d6 sin(6 theta_e) + Psi_d12 sin(12 theta_e)
    Psi_q = psi_md + psi_mq' = Psi_q0 + Psi_q6 cos(6 theta_e) + Psi_q12 cos(12 theta_e)

(``'`` = d/d theta_e), so for n = 6, 12::

    Psi_dn = -(n psi_dn + psi_qn),   Psi_qn = psi_dn + n psi_qn,   Psi_q0 = psi_pm

which is exactly the sin/cos pattern of the paper's eq. (4) — the paper's "q" flux is the
torque-producing EMF flux, ``t_e = 3/2 p (Psi_d i_d + Psi_q i_q)`` (eq. (3) at ``i_d = 0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from .errors import ParameterError
from .machines import PMSMParams, RatedValues, _param, _Validated

__all__ = ["FluxHarmonics", "CoggingParams", "PMSMThermalParams", "SaturationParams", "PMSMExtras",
           "EMFCoefficients", "GRCAR_PMAC_EXTRAS", "grcar_pmac_extras", "cogging_base_order",
           "rated_current", "torque_constant"]


@dataclass(frozen=True)
class EMFCoefficients:
    """The paper's Fourier coefficients of the EMF flux (eq. (4)), ``p_Psi`` of eq. (10).

    Order of :meth:`as_tuple` is the paper's ``p_Psi = [Psi_d6, Psi_d12, Psi_q0, Psi_q6,
    Psi_q12]`` [V s].
    """

    Psi_d6: float
    Psi_d12: float
    Psi_q0: float
    Psi_q6: float
    Psi_q12: float

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        return (self.Psi_d6, self.Psi_d12, self.Psi_q0, self.Psi_q6, self.Psi_q12)

    def scaled(self, k: float) -> "EMFCoefficients":
        return EMFCoefficients(*(k * v for v in self.as_tuple()))


@dataclass(frozen=True)
class FluxHarmonics(_Validated):
    """6th/12th harmonics of the magnet flux linkage in the rotor frame (flux-linkage form).

    Values at the reference magnet temperature; all scale with the magnet's remanence.
    """

    psi_d6: float = _param("V s", "any", "d-axis flux linkage, cos(6 theta_e) coefficient", 0.0)
    psi_d12: float = _param("V s", "any", "d-axis flux linkage, cos(12 theta_e) coefficient", 0.0)
    psi_q6: float = _param("V s", "any", "q-axis flux linkage, sin(6 theta_e) coefficient", 0.0)
    psi_q12: float = _param("V s", "any", "q-axis flux linkage, sin(12 theta_e) coefficient", 0.0)

    def emf_coefficients(self, psi_pm: float) -> EMFCoefficients:
        """The paper's eq. (4) coefficients for fundamental ``psi_pm`` [V s]."""
        return EMFCoefficients(
            Psi_d6=-(6.0 * self.psi_d6 + self.psi_q6),
            Psi_d12=-(12.0 * self.psi_d12 + self.psi_q12),
            Psi_q0=psi_pm,
            Psi_q6=self.psi_d6 + 6.0 * self.psi_q6,
            Psi_q12=self.psi_d12 + 12.0 * self.psi_q12)

    @classmethod
    def from_emf(cls, Psi_d6: float = 0.0, Psi_d12: float = 0.0, Psi_q6: float = 0.0,
                 Psi_q12: float = 0.0) -> "FluxHarmonics":
        """Flux-linkage harmonics whose EMF coefficients are the given ones (inverse map).

        For order n: ``-n x - y = Psi_dn``, ``x + n y = Psi_qn`` with ``x = psi_dn``,
        ``y = psi_qn``, hence ``y = (Psi_dn + n Psi_qn)/(n^2 - 1)``, ``x = Psi_qn - n y``.
        """
        out = {}
        for n, pd, pq in ((6, Psi_d6, Psi_q6), (12, Psi_d12, Psi_q12)):
            y = (pd + n * pq) / (n * n - 1.0)
            out[f"psi_d{n}"] = pq - n * y
            out[f"psi_q{n}"] = y
        return cls.from_mapping(out, "FluxHarmonics.from_emf")


@dataclass(frozen=True)
class CoggingParams(_Validated):
    """Cogging torque, Fourier series in the mechanical angle (paper eq. (19)).

    ``t_c(theta_m) = s^2 sum_nu (a_nu cos(nu N_c theta_m) + b_nu sin(nu N_c theta_m))`` with
    the base order ``N_c = lcm(Ns, 2p)`` (cogging periods per mechanical revolution; 24 for
    Ns = 24, p = 4) and ``s`` the magnet's remanence ratio (cogging ~ B_r^2). Values at the
    reference magnet temperature [N m].
    """

    a1: float = _param("N m", "any", "cos(N_c theta_m) coefficient", 0.0)
    b1: float = _param("N m", "any", "sin(N_c theta_m) coefficient", 0.0)
    a2: float = _param("N m", "any", "cos(2 N_c theta_m) coefficient", 0.0)
    b2: float = _param("N m", "any", "sin(2 N_c theta_m) coefficient", 0.0)
    a3: float = _param("N m", "any", "cos(3 N_c theta_m) coefficient", 0.0)
    b3: float = _param("N m", "any", "sin(3 N_c theta_m) coefficient", 0.0)

    def terms(self, Ns: int | None, p: int) -> list[tuple[int, float, float]]:
        """``[(k, a_k, b_k), ...]`` with the mechanical order ``k = nu lcm(Ns, 2p)``."""
        coeffs = ((self.a1, self.b1), (self.a2, self.b2), (self.a3, self.b3))
        if not any(a or b for a, b in coeffs):
            return []
        if Ns is None:
            raise ParameterError("cogging: the machine's Ns (stator slots) is needed for cogging orders")
        n_c = cogging_base_order(Ns, p)
        return [(nu * n_c, a, b) for nu, (a, b) in enumerate(coeffs, start=1) if a or b]

    def peak(self) -> float:
        """Upper bound of ``|t_c|`` [N m] (sum of the harmonic amplitudes)."""
        return sum(math.hypot(a, b) for a, b in ((self.a1, self.b1), (self.a2, self.b2),
                                                  (self.a3, self.b3)))


@dataclass(frozen=True)
class PMSMThermalParams(_Validated):
    """Two-node thermal model (stator winding + iron; rotor magnets) and temperature laws.

    ``C_s dT_s/dt = P_cu + (1 - f_r) P_fe - G_sa (T_s - T_amb) - G_sr (T_s - T_r)``;
    ``C_r dT_r/dt = f_r P_fe + G_sr (T_s - T_r) - G_ra (T_r - T_amb)``;
    ``R = R_ref (1 + alpha_cu (T_s - T_ref))``; magnet remanence ratio
    ``s = 1 + alpha_pm (T_r - T_ref)``; iron loss ``P_fe = s^2 (k_h |omega_e| + k_e omega_e^2)``
    taken from the shaft as a drag torque.
    """

    T_ref: float = _param("degC", "any", "reference temperature of R, psi_pm, harmonics, cogging", 20.0)
    T_amb: float = _param("degC", "any", "ambient temperature", 20.0)
    alpha_pm: float = _param("1/K", "any", "magnet remanence temperature coefficient (NdFeB ~ -1e-3)", -1.0e-3)
    alpha_cu: float = _param("1/K", ">=0", "copper resistance temperature coefficient", 3.93e-3)
    C_s: float = _param("J/K", ">0", "heat capacity of the stator node (winding + iron)", 2000.0)
    C_r: float = _param("J/K", ">0", "heat capacity of the rotor node (magnets + rotor iron)", 600.0)
    G_sa: float = _param("W/K", ">0", "stator-ambient thermal conductance", 2.0)
    G_sr: float = _param("W/K", ">=0", "stator-rotor (air gap) thermal conductance", 0.8)
    G_ra: float = _param("W/K", ">=0", "rotor-ambient (shaft, end caps) thermal conductance", 0.25)
    k_h: float = _param("W s/rad", ">=0", "hysteresis loss coefficient, P_h = k_h |omega_e|", 0.012)
    k_e: float = _param("W s^2/rad^2", ">=0", "eddy-current loss coefficient, P_e = k_e omega_e^2", 1.0e-5)
    f_r: float = _param("-", ">=0", "fraction of the iron loss deposited in the rotor", 0.2)

    def _check_relations(self, section: str) -> None:
        if self.alpha_pm > 0.0:
            raise ParameterError(f"{section}.alpha_pm: magnet remanence falls with temperature, "
                                 f"must be <= 0 1/K, got {self.alpha_pm!r}")
        if self.f_r > 1.0:
            raise ParameterError(f"{section}.f_r: a fraction, must be in [0, 1], got {self.f_r!r}")
        if 1.0 + self.alpha_pm * (200.0 - self.T_ref) <= 0.0:
            raise ParameterError(f"{section}.alpha_pm: remanence would vanish below 200 degC")


@dataclass(frozen=True)
class SaturationParams(_Validated):
    """Magnetic saturation of the stator iron: flux linkage saturating with the axis current.

    Per axis ``x = d, q`` the current-dependent part of the flux linkage is
    ``psi_x(i_x) = L_x0 i_sat,x atan(i_x / i_sat,x)`` (0 for ``i_sat,x = 0``: linear,
    ``L_x0 i_x``), so the incremental (differential) inductance falls with current,

    ``L_x,inc(i) = dpsi_x/di_x = L_x0 / (1 + (i / i_sat,x)^2)``,

    and the secant inductance ``psi_x/i_x = L_x0 (1 - (i/i_sat,x)^2/3 + ...)`` (the diagnoser's
    ``L (1 - k i^2)`` with ``k = 1/(3 i_sat^2)``). ``psi_x`` is monotonic and bounded by
    ``L_x0 i_sat,x pi/2`` (a saturating iron, never a falling flux). Each axis saturates
    with its own current only (no cross-saturation), so the flux map has a symmetric
    Jacobian and derives from the magnetic energy
    ``W_mag = 3/2 sum_x int_0^{i_x} i dpsi_x = 3/4 sum_x L_x0 i_sat,x^2 ln(1 + (i_x/i_sat,x)^2)``;
    the torque is the co-energy derivative (:mod:`drive_plant.pmsm`). Default: off.
    """

    i_sat_d: float = _param("A", ">=0", "d-axis saturation current (L_d,inc halves at it); 0: linear", 0.0)
    i_sat_q: float = _param("A", ">=0", "q-axis saturation current (L_q,inc halves at it); 0: linear", 0.0)

    @property
    def active(self) -> bool:
        return self.i_sat_d > 0.0 or self.i_sat_q > 0.0

    @staticmethod
    def axis_flux(L0: float, i_sat: float, i: float) -> tuple[float, float]:
        """``(psi_x(i), L_x,inc(i))`` [V s], [H] of one axis (linear for ``i_sat = 0``)."""
        if i_sat <= 0.0:
            return L0 * i, L0
        x = i / i_sat
        return L0 * i_sat * math.atan(x), L0 / (1.0 + x * x)

    @staticmethod
    def axis_energy(L0: float, i_sat: float, i: float) -> float:
        """``int_0^i i' dpsi_x(i')`` [J per unit of the 3/2 factor]: ``L0 i_sat^2/2 ln(1 + (i/i_sat)^2)``."""
        if i_sat <= 0.0:
            return 0.5 * L0 * i * i
        return 0.5 * L0 * i_sat * i_sat * math.log1p((i / i_sat) ** 2)


@dataclass(frozen=True)
class PMSMExtras:
    """The PMSM plant's non-ideal effects: flux harmonics, cogging, thermal model, saturation."""

    flux: FluxHarmonics = FluxHarmonics()
    cogging: CoggingParams = CoggingParams()
    thermal: PMSMThermalParams = PMSMThermalParams()
    saturation: SaturationParams = SaturationParams()

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, section: str = "pmsm_extras") -> "PMSMExtras":
        """From ``{"flux": {...}, "flux_emf": {...}, "cogging": {...}, "thermal": {...},
        "saturation": {...}}``.

        ``flux_emf`` gives the harmonics in the paper's EMF form (``Psi_d6``, ``Psi_d12``,
        ``Psi_q6``, ``Psi_q12``); it excludes ``flux``.
        """
        data = dict(data or {})
        unknown = sorted(set(data) - set(EXTRAS_SECTIONS))
        if unknown:
            raise ParameterError(f"{section}: unknown section(s) {', '.join(unknown)}; "
                                 f"known: {', '.join(EXTRAS_SECTIONS)}")
        for name, values in data.items():
            if values is not None and not isinstance(values, Mapping):
                raise ParameterError(f"{section}.{name}: must be a mapping of parameters, got {values!r}")
        if "flux" in data and "flux_emf" in data:
            raise ParameterError(f"{section}: give flux or flux_emf, not both")
        if "flux_emf" in data:
            emf = dict(data["flux_emf"] or {})
            bad = sorted(set(emf) - {"Psi_d6", "Psi_d12", "Psi_q6", "Psi_q12"})
            if bad:
                raise ParameterError(f"{section}.flux_emf: unknown key(s) {', '.join(bad)}")
            for k, v in emf.items():
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ParameterError(f"{section}.flux_emf.{k}: must be a finite number [V s], got {v!r}")
            flux = FluxHarmonics.from_emf(**{k: float(v) for k, v in emf.items()})
        else:
            flux = FluxHarmonics.from_mapping(data.get("flux"), f"{section}.flux")
        return cls(flux=flux,
                   cogging=CoggingParams.from_mapping(data.get("cogging"), f"{section}.cogging"),
                   thermal=PMSMThermalParams.from_mapping(data.get("thermal"), f"{section}.thermal"),
                   saturation=SaturationParams.from_mapping(data.get("saturation"), f"{section}.saturation"))

    def to_mapping(self) -> dict[str, Any]:
        """The sections as plain data (``saturation`` only when active: descriptions of runs
        without it stay as they were)."""
        out = {"flux": self.flux.to_mapping(), "cogging": self.cogging.to_mapping(),
               "thermal": self.thermal.to_mapping()}
        if self.saturation.active:
            out["saturation"] = self.saturation.to_mapping()
        return out

    def with_overrides(self, overrides: str | Mapping[str, Any] | None,
                       section: str = "extras") -> "PMSMExtras":
        """These extras with ``overrides`` (mapping or JSON/YAML text of sections) overlaid.

        Each given section's keys replace those of the section here (``flux_emf`` replaces
        the ``flux`` section as a whole); the result is validated by :meth:`from_mapping`, so
        a bad key or value raises a :class:`ParameterError` naming ``section.key``. Empty
        text or ``None``: unchanged. The PMSM counterpart of
        :func:`drive_core.machines.load_machine_with_overrides`.
        """
        import yaml

        from .yamlio import safe_load as _yaml_load

        if overrides is None or (isinstance(overrides, str) and not overrides.strip()):
            return self
        if isinstance(overrides, str):
            try:
                overrides = _yaml_load(overrides)
            except yaml.YAMLError as exc:
                raise ParameterError(f"{section}: not valid JSON/YAML ({exc})") from None
        if not isinstance(overrides, Mapping):
            raise ParameterError(f"{section}: must be a mapping of sections "
                                 f"({', '.join(EXTRAS_SECTIONS)}), got {overrides!r}")
        data = self.to_mapping()
        data["saturation"] = self.saturation.to_mapping()
        for name, values in overrides.items():
            if name not in EXTRAS_SECTIONS:
                raise ParameterError(f"{section}: unknown section {name!r}; known: {', '.join(EXTRAS_SECTIONS)}")
            if not isinstance(values, Mapping):
                raise ParameterError(f"{section}.{name}: must be a mapping of parameters, got {values!r}")
            if name == "flux_emf":
                data.pop("flux", None)
                data["flux_emf"] = dict(values)
                continue
            if name == "flux" and "flux_emf" in overrides:
                raise ParameterError(f"{section}: give flux or flux_emf, not both")
            merged = dict(data.get(name) or {})
            merged.update(values)
            data[name] = merged
        return PMSMExtras.from_mapping(data, section)

    def replace(self, **sections) -> "PMSMExtras":
        """A copy with whole sections replaced, e.g. ``replace(cogging=CoggingParams())``."""
        import dataclasses
        return dataclasses.replace(self, **sections)


#: The sections of :meth:`PMSMExtras.from_mapping`.
EXTRAS_SECTIONS = ("flux", "flux_emf", "cogging", "thermal", "saturation")


def cogging_base_order(Ns: int, p: int) -> int:
    """Cogging periods per mechanical revolution, ``lcm(Ns, 2p)`` (24 for Ns = 24, p = 4)."""
    if Ns <= 0 or p <= 0:
        raise ParameterError(f"cogging: Ns ({Ns!r}) and p ({p!r}) must be positive integers")
    return Ns * 2 * p // math.gcd(Ns, 2 * p)


def torque_constant(params: PMSMParams) -> float:
    """``k_t = 3/2 p psi_pm`` [N m/A] (amplitude-invariant dq, surface PM, i_d = 0)."""
    return 1.5 * params.p * params.psi_pm


def rated_current(params: PMSMParams, rated: RatedValues) -> float:
    """Peak phase current (= |i_dq|) for the rated torque, ``T_r / (3/2 p psi_pm)`` [A]."""
    if rated.T is None:
        raise ParameterError("rated.T: needed for the rated current")
    return rated.T / torque_constant(params)


#: The paper's injected harmonics (Sec. IV, eq. (24): q-axis EMF flux only) and the rig's
#: assumed cogging (2 % + 1 % of the 9.5 N m rated torque, orders 24 and 48 per revolution)
#: and thermal data (a ~3 kW, ~8 kg servo motor); see docs/pmsm.md.
GRCAR_PMAC_EXTRAS: dict[str, Any] = {
    "flux_emf": {"Psi_d6": 0.0, "Psi_d12": 0.0, "Psi_q6": 0.004, "Psi_q12": 0.002},
    "cogging": {"a1": 0.19, "b1": 0.0, "a2": 0.0, "b2": 0.095},
    "thermal": {"T_ref": 20.0, "T_amb": 20.0, "alpha_pm": -1.0e-3, "alpha_cu": 3.93e-3,
                "C_s": 2000.0, "C_r": 600.0, "G_sa": 2.0, "G_sr": 0.8, "G_ra": 0.25,
                "k_h": 0.012, "k_e": 1.0e-5, "f_r": 0.2},
}


def grcar_pmac_extras() -> PMSMExtras:
    """:class:`PMSMExtras` of the Grčar et al. rig (:data:`GRCAR_PMAC_EXTRAS`)."""
    return PMSMExtras.from_mapping(GRCAR_PMAC_EXTRAS, "GRCAR_PMAC_EXTRAS")
