"""``rig``: the rig's single command-line entry point.

Subcommands::

    rig list                          scenarios, machines and node executables
    rig node PKG EXE [--ros-args ..]  start one node (as ros2 run would)
    rig run SCENARIO [-p k=v ..]      run an experiment: bag + PNG + report
    rig demo                          the default experiment through the ROS graph
    rig record -o BAG                 record the rig's topics from a running graph
    rig replay BAG [--run NODES]      republish a bag; optionally run estimator/protection
                                      nodes against it and record their outputs
    rig inspect BAG                   what a bag holds
    rig bench                         throughput, measured side by side
    rig machine NAME                  a machine's validated parameters
    rig diagnose REC --json OUT       name the physics a model leaves out (drive_diagnosis)
    rig diagnose-bench [--n N]        concealed-effect benchmark of rig diagnose
    rig report seed002 [-o DIR]       seed 002's datasheet and claims checked against recordings

Errors the user can fix (unknown parameter, missing bag, missing topic) print one line
naming the problem and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drive_core.errors import RigError


def _kv(items: list[str] | None) -> dict[str, str]:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise RigError(f"expected NAME=VALUE, got {item!r}")
        out[key.strip()] = value.strip()
    return out


def cmd_list(args) -> int:
    from drive_core.machines import builtin_machines

    from . import scenarios
    from .runner import list_executables

    print("scenarios:")
    for name in scenarios.names():
        params = ", ".join(f"{k}={v!r}" for k, v in scenarios.parameters(name).items())
        print(f"  {name:24s} {scenarios.doc(name)}\n  {'':24s} ({params})")
    print("machines:\n  " + "\n  ".join(builtin_machines()))
    print("node executables (rig node PKG EXE):")
    for pkg, exes in sorted(list_executables().items()):
        print(f"  {pkg}: {', '.join(exes)}")
    return 0


def cmd_node(args) -> int:
    from .runner import exec_node

    exec_node(args.package, args.executable, args.rest)
    return 0  # not reached


def cmd_run(args) -> int:
    from .experiment import run_experiment

    result = run_experiment(args.scenario, params=_kv(args.param), mode=args.mode,
                            out=Path(args.out) if args.out else None, plot=not args.no_plot,
                            progress=not args.quiet)
    print(result.summary())
    return 0 if result.ok else 1


def cmd_demo(args) -> int:
    from .experiment import run_experiment

    result = run_experiment("speed_step", mode="graph", progress=True)
    print(result.summary())
    return 0 if result.ok else 1


def cmd_record(args) -> int:
    from .runner import exec_node

    ros_args = ["--ros-args", "-p", f"output:={args.output}"]
    if args.topics:
        ros_args += ["-p", f"topics:={args.topics}"]
    if args.description:
        ros_args += ["-p", f"description_file:={args.description}"]
    exec_node("drive_rig", "recorder", ros_args)
    return 0


def cmd_replay(args) -> int:
    from .replay import replay

    result = replay(Path(args.bag), run_nodes=[n for n in (args.run or "").split(",") if n],
                    out=Path(args.out) if args.out else None, rate=args.rate, topics=args.topics)
    print(result)
    return 0


def cmd_inspect(args) -> int:
    from .bagio import inspect_bag

    print(inspect_bag(args.bag))
    return 0


def cmd_bench(args) -> int:
    from .bench import im_bench_line, run_bench

    if args.im:
        print(im_bench_line(quick=args.quick, accuracy=args.accuracy, full=args.full))
        return 0
    print(run_bench(duration=args.duration, quick=args.quick))
    return 0


def cmd_report(args) -> int:
    from .seed002_report import write_report

    out = Path(args.out) if args.out else Path("seed002_report")
    md, png, checks, rows = write_report(out)
    bad = [c.name for c in checks if not c.consistent]
    nsup = [r["claim"] for r in rows if r["verdict"] in ("not supported", "not reached")]
    print(f"seed 002 report: {md}\n  figure: {png}\n  {len(bad)} of {len(checks)} datasheet checks "
          f"inconsistent; {len(nsup)} of {len(rows)} claims not supported by the seed's own model")
    return 0


def cmd_machine(args) -> int:
    from drive_core.machines import dump_machine, load_machine

    print(dump_machine(load_machine(args.name)), end="")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rig", description="Virtual drive test rig (ROS 2 Jazzy).")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("list", help="scenarios, machines, node executables")
    s.set_defaults(fn=cmd_list)

    s = sub.add_parser("node", help="start one node: rig node PKG EXE [--ros-args ...]")
    s.add_argument("package")
    s.add_argument("executable")
    s.add_argument("rest", nargs=argparse.REMAINDER, help="arguments for the node (--ros-args ...)")
    s.set_defaults(fn=cmd_node)

    s = sub.add_parser("run", help="run a named experiment")
    s.add_argument("scenario")
    s.add_argument("-p", "--param", action="append", metavar="NAME=VALUE", help="scenario parameter")
    s.add_argument("--mode", choices=("graph", "container", "composed"), default="graph",
                   help="graph: one ROS process per node (default); container: the same ROS nodes in "
                        "one process (drive_rig container); composed: one process, no middleware")
    s.add_argument("-o", "--out", help="bag directory to write (default bags/<scenario>-<mode>-<time>)")
    s.add_argument("--no-plot", action="store_true")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(fn=cmd_run)

    s = sub.add_parser("demo", help="the default experiment through the ROS graph")
    s.set_defaults(fn=cmd_demo)

    s = sub.add_parser("record", help="record the rig's topics (until SIGINT)")
    s.add_argument("-o", "--output", required=True)
    s.add_argument("--topics", help="comma-separated topic keys (default: all rig topics)")
    s.add_argument("--description", help="YAML file describing the experiment")
    s.set_defaults(fn=cmd_record)

    s = sub.add_parser("replay", help="republish a bag; optionally run nodes against it")
    s.add_argument("bag")
    s.add_argument("--run", help="comma-separated nodes to run against the replay "
                                 "(load_torque_observer, supervisor), configured from the bag's description")
    s.add_argument("-o", "--out", help="record the replay and the nodes' outputs into this bag")
    s.add_argument("--rate", type=float, default=0.0, help="x recorded time (0: as fast as flow control allows)")
    s.add_argument("--topics", help="comma-separated topic keys to republish")
    s.set_defaults(fn=cmd_replay)

    s = sub.add_parser("inspect", help="summarise a bag")
    s.add_argument("bag")
    s.set_defaults(fn=cmd_inspect)

    s = sub.add_parser("bench", help="throughput benchmark, ratios measured side by side")
    s.add_argument("--duration", type=float, default=3.0, help="seconds per measurement")
    s.add_argument("--quick", action="store_true", help="shorter runs")
    s.add_argument("--im", action="store_true",
                   help="only issue 3's figure: the induction-motor rig composed, with its bag")
    s.add_argument("--accuracy", action="store_true",
                   help="with --im: also the accuracy against finer steps (several minutes)")
    s.add_argument("--full", action="store_true",
                   help="with --im: time the whole 4000 s run instead of a 100 s segment")
    s.set_defaults(fn=cmd_bench)

    s = sub.add_parser("report", help="consistency reports: seed002 (datasheet values and claims vs recordings)")
    s.add_argument("name", choices=("seed002",))
    s.add_argument("-o", "--out", help="directory for the Markdown, PNG and bags (default ./seed002_report)")
    s.set_defaults(fn=cmd_report)

    s = sub.add_parser("machine", help="print a machine's validated parameters")
    s.add_argument("name")
    s.set_defaults(fn=cmd_machine)

    # rig diagnose / rig diagnose-bench (issue 5): implemented in drive_diagnosis
    from drive_diagnosis.cli import add_parsers as _add_diagnosis_parsers
    _add_diagnosis_parsers(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        rc = args.fn(args)
        sys.stdout.flush()          # a closed pipe shows here, not in the interpreter's exit
        return rc
    except RigError as exc:
        print(f"rig: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rig: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of stdout went away (rig inspect BAG | head): exit quietly, as a process
        # ended by SIGPIPE would (128 + 13); stdout goes to devnull so that the interpreter's
        # final flush does not raise again
        import os
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
        return 141


if __name__ == "__main__":
    sys.exit(main())
