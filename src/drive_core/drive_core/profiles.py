"""Time profiles for references and load commands: one small declarative language.

A profile is given as a mapping (or its JSON text, so it fits a ROS string parameter):

- ``{"kind": "constant", "value": v}``
- ``{"kind": "step", "t0": s, "before": v0, "after": v1}``
- ``{"kind": "ramp", "t0": s, "t1": s, "v0": v0, "v1": v1}`` (constant outside [t0, t1])
- ``{"kind": "steps", "points": [[t, v], ...]}`` piecewise constant: v from t on
- ``{"kind": "pwl", "points": [[t, v], ...]}`` piecewise linear, held outside
- ``{"kind": "pulses", "t0": s, "period": s, "width": s, "low": v0, "high": v1, "count": n}``
  (repeated overloads)

Units are those of the signal (rad/s for speed, N m for torque, V for voltage).
"""

from __future__ import annotations

import bisect
import json
import math
from dataclasses import dataclass
from typing import Any, Mapping

from .errors import ParameterError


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
                "pulses": ("t0", "period", "width", "low", "high")}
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

    def value(self, t: float) -> float:
        """Profile value at time ``t`` [s]."""
        d = _cache(self.spec[0])
        kind = d["kind"]
        if kind == "constant":
            return d["value"]
        if kind == "step":
            return d["after"] if t >= d["t0"] else d["before"]
        if kind == "ramp":
            if t <= d["t0"]:
                return d["v0"]
            if t >= d["t1"]:
                return d["v1"]
            return d["v0"] + (d["v1"] - d["v0"]) * (t - d["t0"]) / (d["t1"] - d["t0"])
        if kind == "steps":
            ts, vs = d["_t"], d["_v"]
            i = bisect.bisect_right(ts, t) - 1
            return vs[i] if i >= 0 else 0.0
        if kind == "pwl":
            ts, vs = d["_t"], d["_v"]
            if t <= ts[0]:
                return vs[0]
            if t >= ts[-1]:
                return vs[-1]
            i = bisect.bisect_right(ts, t) - 1
            return vs[i] + (vs[i + 1] - vs[i]) * (t - ts[i]) / (ts[i + 1] - ts[i])
        if kind == "pulses":
            if t < d["t0"]:
                return d["low"]
            n, phase = divmod(t - d["t0"], d["period"])
            if "count" in d and n >= d["count"]:
                return d["low"]
            return d["high"] if phase < d["width"] else d["low"]
        raise AssertionError(kind)


_PARSED: dict[str, dict] = {}


def _cache(text: str) -> dict:
    d = _PARSED.get(text)
    if d is None:
        d = json.loads(text)
        if "points" in d:
            d["_t"] = [float(p[0]) for p in d["points"]]
            d["_v"] = [float(p[1]) for p in d["points"]]
        _PARSED[text] = d
    return d
