"""Command-line shells of the diagnosis (hosted by ``rig``; see drive_rig.cli).

``rig diagnose RECORDING [--model FILE] --json OUT [--report DIR] [--rerun]`` and
``rig diagnose-bench [--n N] [--seed S] [--out DIR]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parsers(sub) -> None:
    """Add the ``diagnose`` and ``diagnose-bench`` subcommands to ``rig``'s subparsers."""
    s = sub.add_parser("diagnose", help="name the physics a model leaves out of a recording (issue 5)")
    s.add_argument("recording", help="bag directory, .mcap or .csv (with its sidecar .yaml)")
    s.add_argument("--model", help="nominal machine YAML (default: the recording's own description)")
    s.add_argument("--json", required=True, help="write the diagnosis JSON here")
    s.add_argument("--report", help="write report.md and PNG figures into this directory")
    s.add_argument("--model-out", help="updated machine YAML (default: <json stem>.model.yaml)")
    s.add_argument("--rerun", action="store_true",
                   help="re-run the recorded experiment with the nominal and the updated model and compare "
                        "both with the recording (adds 'reproduction' to the JSON and the report)")
    s.set_defaults(fn=cmd_diagnose)
    s = sub.add_parser("diagnose-bench", help="concealed-effect benchmark of rig diagnose (+ PySINDy baseline)")
    s.add_argument("--n", type=int, default=10, help="number of recordings")
    s.add_argument("--seed", type=int, default=1)
    s.add_argument("--out", help="directory for bags, truth and results (default bags/diagnose-bench-<seed>)")
    s.add_argument("--machines", default="dc,pmsm", help="comma-separated: dc, pmsm, induction")
    s.add_argument("--no-baseline", action="store_true", help="skip the PySINDy baseline")
    s.add_argument("--sizes", choices=("normal", "hard"), default="normal",
                   help="effect size ranges (hard: the low end, just above the tuning tolerances)")
    s.add_argument("--effect", help="only recordings hiding this effect (the draw conditioned on it), "
                                    "e.g. saturation")
    s.add_argument("--generator", choices=("rig", "independent"), default="rig",
                   help="who makes the recordings: the rig's own plants (default) or the independent "
                        "truth simulator drive_truthsim (DSP-drive timing, its own effect laws, "
                        "user-written sidecars; --machines default dc,pmsm,induction)")
    s.add_argument("--timing", action="store_true",
                   help="instead: wall time of rig diagnose on a 20 s recording (DC, PMSM and IM)")
    s.add_argument("--rerun", action="store_true",
                   help="also re-run each experiment with the updated model (rig diagnose --rerun) and "
                        "record the reproduction ratios per case in summary.json")
    s.set_defaults(fn=cmd_bench)


#: exit status of ``rig diagnose`` for a recording it could not analyse (JSON status not_analysed)
NOT_ANALYSED = 3


def cmd_diagnose(args) -> int:
    import json
    import sys

    from drive_core.errors import RigError

    from .diagnose import diagnose, not_analysed

    try:
        d = diagnose(args.recording, model=args.model, report_dir=args.report, json_out=args.json,
                     model_out=args.model_out, rerun=args.rerun)
    except RigError as exc:
        # contract: a recording the tool could not analyse gets status not_analysed with the
        # reason and a non-zero exit, never an empty effects list
        doc = not_analysed(args.recording, str(exc))
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=2))
        print(f"rig: error: not analysed: {exc} (written to {args.json} as status not_analysed)",
              file=sys.stderr)
        return NOT_ANALYSED
    if d.effects:
        print(f"{Path(args.recording).name}: {len(d.effects)} missing effect(s) ({d.path} comparison):")
        for e in d.effects:
            print(f"  {e['name']}: {e['evidence']} (held-out rms x{e['improvement']:.1f} better)")
    else:
        print(f"{Path(args.recording).name}: nothing missing ({d.path} comparison)")
    for s, v in d.fit_before.items():
        a = d.fit_after.get(s)
        if a:
            r = d.fit_refined.get(s, v)
            print(f"  {s}: held-out rms {v['rms']:.4g} (refined {r['rms']:.4g}) -> {a['rms']:.4g} in the "
                  f"{v['band_Hz']:.0f} Hz band (NRMSE {v['nrmse']:.3g} -> {a['nrmse']:.3g}; "
                  f"wideband {v['rms_wideband']:.4g} -> {a['rms_wideband']:.4g})")
    print(f"  json: {args.json}")
    if args.report:
        print(f"  report: {Path(args.report) / 'report.md'}")
    rep = d.reproduction
    if isinstance(rep, dict):
        import sys
        print(f"rig diagnose --rerun: {rep['refused']}", file=sys.stderr)
        return 2
    if rep is not None:
        print(f"  re-run of {rep.scenario} (rms to the recording, nominal -> updated model):")
        for s, v in rep.signals.items():
            fl = f"; sensitivity floor {v['floor_rms']:.3g}" if "floor_rms" in v else ""
            print(f"    {s}: {v['nominal_rms']:.4g} -> {v['updated_rms']:.4g} {v['unit']} (x{v['ratio']:.1f}{fl})")
        for n in rep.not_reproducible:
            print(f"    not reproducible: {n}")
    return 0


def cmd_bench(args) -> int:
    from .bench import run_bench, timing_bench

    if args.timing:
        timing_bench(Path(args.out or "bags/diagnose-timing"))
        return 0
    if args.generator == "independent":
        from .bench_independent import run_independent_bench
        machines = args.machines if args.machines != "dc,pmsm" else "dc,pmsm,induction"
        s = run_independent_bench(n=args.n, seed=args.seed, out=args.out,
                                  machines=tuple(m.strip() for m in machines.split(",") if m.strip()))
        print(s["markdown"])
        return 0
    s = run_bench(n=args.n, seed=args.seed, out=args.out,
                  machines=tuple(m.strip() for m in args.machines.split(",") if m.strip()),
                  baseline=not args.no_baseline, sizes=args.sizes, effect=args.effect, rerun=args.rerun)
    print(s["markdown"])
    return 0


def standalone(argv=None) -> int:
    p = argparse.ArgumentParser(prog="rig")
    add_parsers(p.add_subparsers(dest="command", required=True))
    args = p.parse_args(argv)
    return args.fn(args)
