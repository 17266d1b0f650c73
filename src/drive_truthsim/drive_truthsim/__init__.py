"""drive_truthsim: an independent "truth" simulator of speed-controlled DC, PMSM and induction
drives with hidden effects, writing recordings in the rig's contract (CSV + sidecar YAML) and
a separate truth file per recording.

It shares no code with the rig's plant, control or diagnosis packages: the machine models
(``plant``), the drive (``drive``), the effects (``effects``) and the output (``recording``)
are written from textbook equations, cited in each module.

API
---
``draw_cases(n, seed, machines)``, ``complete_case(case)``, ``generate(case, out_dir)``,
``public_shapes(out_dir, seed)``; command line ``python -m drive_truthsim``.
"""

from .cases import complete_case, draw_cases, generate
from .public import public_shapes

__all__ = ["draw_cases", "complete_case", "generate", "public_shapes"]
