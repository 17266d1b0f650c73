"""Time profiles for references and load commands: one small declarative language.

A profile is given as a mapping (or its JSON text, so it fits a ROS string parameter):

- ``{"kind": "constant", "value": v}``
- ``{"kind": "step", "t0": s, "before": v0, "after": v1}``
- ``{"kind": "ramp", "t0": s, "t1": s, "v0": v0, "v1": v1}`` (constant outside [t0, t1])
- ``{"kind": "steps", "points": [[t, v], ...]}`` piecewise constant: v from t on
- ``{"kind": "pwl", "points": [[t, v], ...]}`` piecewise linear, held outside
- ``{"kind": "pulses", "t0": s, "period": s, "width": s, "low": v0, "high": v1, "count": n}``
- ``{"kind": "sine", "t0": s, "offset": v, "amplitude": a, "frequency": f, "phase": rad}``:
  ``offset`` before ``t0``, then ``offset + amplitude sin(2 pi f (t - t0) + phase)`` (a
  periodic disturbance for the load machine)
  (repeated overloads)

Units are those of the signal (rad/s for speed, N m for torque, V for voltage).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .errors import ParameterError
from .profile_kernels import KINDS, profile_value


@dataclass(frozen=True)
class Profile:
    """A validated profile; ``value(t)`` evaluates it at time ``t`` [s]."""

    spec: tuple  # canonical JSON text, kept hashable

    @classmethod
    def parse(cls, spec: str | Mapping[str, Any] | float | int, what: str = "profile") -> "Profile":
        if isinstance(spec, (int, float)) and not isinstance(spec, bool):
            spec = {"kind": "constant", "value": float(spec)}
        if isinstance(spec, str):
            text = spec.strip() or '{"kind": "constant", "value": 0.0}'
            try:
                spec = json.loads(text)
            except json.JSONDecodeError as exc:
                raise ParameterError(f"{what}: not valid JSON ({exc.msg}): {text!r}") from None
            if isinstance(spec, (int, float)):
                spec = {"kind": "constant", "value": float(spec)}
        if not isinstance(spec, Mapping):
            raise ParameterError(f"{what}: must be a mapping with a 'kind', got {spec!r}")
        p = cls((json.dumps(dict(spec), sort_keys=True),))
        p._validate(what)
        return p

    @property
    def data(self) -> dict:
        return json.loads(self.spec[0])

    def to_json(self) -> str:
        return self.spec[0]

    def _validate(self, what: str) -> None:
        d = self.data
        need = {"constant": ("value",), "step": ("t0", "before", "after"),
                "ramp": ("t0", "t1", "v0", "v1"), "steps": ("points",), "pwl": ("points",),
                "pulses": ("t0", "period", "width", "low", "high"),
                "sine": ("t0", "offset", "amplitude", "frequency", "phase")}
        kind = d.get("kind")
        if kind not in need:
            raise ParameterError(f"{what}: kind must be one of {', '.join(need)}, got {kind!r}")
        extra = set(d) - set(need[kind]) - {"kind", "count"}
        if extra:
            raise ParameterError(f"{what}: unknown key(s) {', '.join(sorted(extra))} for kind {kind}")
        for k in need[kind]:
            if k not in d:
                raise ParameterError(f"{what}: kind {kind} needs {k!r}")
            if k != "points" and (not isinstance(d[k], (int, float)) or not math.isfinite(d[k])):
                raise ParameterError(f"{what}.{k}: must be a finite number, got {d[k]!r}")
        if kind in ("steps", "pwl"):
            pts = d["points"]
            if not pts or any(len(p) != 2 for p in pts):
                raise ParameterError(f"{what}.points: need a non-empty list of [t, value] pairs")
            ts = [float(p[0]) for p in pts]
            if any(b <= a for a, b in zip(ts, ts[1:])):
                raise ParameterError(f"{what}.points: times must be strictly increasing")
            if not all(math.isfinite(float(p[1])) for p in pts):
                raise ParameterError(f"{what}.points: values must be finite")
        if kind == "ramp" and d["t1"] <= d["t0"]:
            raise ParameterError(f"{what}: ramp needs t1 > t0")
        if kind == "pulses" and not (0 < d["width"] <= d["period"]):
            raise ParameterError(f"{what}: pulses need 0 < width <= period")
        if kind == "sine" and not d["frequency"] >= 0:
            raise ParameterError(f"{what}: sine needs frequency >= 0 Hz, got {d['frequency']!r}")

    def encoded(self) -> tuple:
        """``(kind code, parameters, point times, point values)`` for
        :func:`drive_core.profile_kernels.profile_value` (computed once per profile)."""
        return _encoded(self.spec[0])

    def value(self, t: float) -> float:
        """Profile value at time ``t`` [s] (compiled: :func:`~drive_core.profile_kernels.profile_value`)."""
        kind, prm, ts, vs = _encoded(self.spec[0])
        return profile_value(kind, prm, ts, vs, float(t))


_ENCODED: dict[str, tuple] = {}


def _encoded(text: str) -> tuple:
    e = _ENCODED.get(text)
    if e is None:
        d = json.loads(text)
        kind = d["kind"]
        fields = {"constant": ("value",), "step": ("t0", "before", "after"),
                  "ramp": ("t0", "t1", "v0", "v1"), "steps": (), "pwl": (),
                  "pulses": ("t0", "period", "width", "low", "high"),
                  "sine": ("t0", "offset", "amplitude", "frequency", "phase")}[kind]
        prm = [float(d[f]) for f in fields]
        if kind == "pulses":
            prm += [float(d.get("count", 0)), 1.0 if "count" in d else 0.0]
        pts = d.get("points", [[0.0, 0.0]])
        e = (KINDS.index(kind), np.array(prm + [0.0], dtype=np.float64),
             np.array([float(p[0]) for p in pts], dtype=np.float64),
             np.array([float(p[1]) for p in pts], dtype=np.float64))
        _ENCODED[text] = e
    return e
