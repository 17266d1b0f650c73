"""Command line of the truth simulator.

``python -m drive_truthsim generate --n 60 --seed 1 --out DIR [--machines dc,pmsm,induction]
[--duration S]`` draws ``n`` cases, writes each recording (CSV + sidecar) into ``DIR``, its
truth into ``DIR/truth/`` and the case list into ``DIR/cases.json``.

``python -m drive_truthsim public --out DIR [--seed 0] [--scale 1]`` writes the recordings in
the shapes of the two public data sets (1 ball-screw axis, 12 slow BLDC runs) and
``DIR/cases.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .cases import draw_cases, generate
from .public import BLDC_SPEEDS, public_shapes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m drive_truthsim", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("generate", help="draw and generate random cases")
    g.add_argument("--n", type=int, default=60)
    g.add_argument("--seed", type=int, default=1)
    g.add_argument("--out", required=True)
    g.add_argument("--machines", default="dc,pmsm,induction")
    g.add_argument("--duration", type=float, default=None, help="override every case's duration [s]")
    p = sub.add_parser("public", help="recordings in the shapes of two public data sets")
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scale", type=float, default=1.0, help="duration scale")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.cmd == "generate":
        cases = draw_cases(a.n, a.seed, tuple(a.machines.split(",")))
        if a.duration is not None:
            for c in cases:
                c["duration"] = a.duration
        with open(out / "cases.json", "w") as f:
            json.dump(cases, f, indent=1)
        for i, c in enumerate(cases):
            t0 = time.time()
            path = generate(c, out)
            print(f"[{i + 1}/{len(cases)}] {path.name} {time.time() - t0:.1f} s", flush=True)
    else:
        paths = public_shapes(out, a.seed, a.scale)
        desc = [dict(name=paths[0].stem, kind="axis", seed=a.seed, scale=a.scale)]
        desc += [dict(name=pp.stem, kind="bldc", seed=a.seed, run=i, rev_per_s=v, scale=a.scale)
                 for i, (pp, v) in enumerate(zip(paths[1:], BLDC_SPEEDS))]
        with open(out / "cases.json", "w") as f:
            json.dump(desc, f, indent=1)
        for pp in paths:
            print(pp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
