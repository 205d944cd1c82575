"""`sbdata study run SPEC` and `sbdata study report DIR`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sbdata.argtypes import positive_int
from sbdata.device import DEVICE_HELP, device_argument
from sbdata.jsonfiles import directory_problem


def add_parser(commands) -> None:
    st = commands.add_parser("study", help="run a buffer-mix study from a spec, and report its leaderboard")
    st.set_defaults(run=run)
    sub = st.add_subparsers(dest="study_command", metavar="ACTION", required=True)
    run_parser = sub.add_parser("run", help="expand a spec (eval/*.toml) into runs and execute them, resumably")
    run_parser.add_argument("spec", help="study spec, e.g. eval/smoke.toml")
    run_parser.add_argument("--out", help="results directory (default: runs/study-<name>)")
    run_parser.add_argument(
        "--workers", type=positive_int, default=2, help="parallel worker processes (one torch thread each; default 2)"
    )
    run_parser.add_argument(
        "--amend",
        action="store_true",
        help="take a results directory made by an earlier version of this spec, when every record in it is "
        "still a run of this one (methods, seeds or mixes added)",
    )
    run_parser.add_argument("--quiet", action="store_true", help="no progress bar")
    run_parser.add_argument("--backend", choices=("local", "ray"), default="local")
    run_parser.add_argument("--ray-address", help="an existing Ray cluster (default: start a local one)")
    run_parser.add_argument("--report", metavar="DIR", help="also write the leaderboard and figures to DIR when done")
    run_parser.add_argument(
        "--device", type=device_argument, help=f"{DEVICE_HELP}; default: the spec's device key, else cpu"
    )
    run_parser.add_argument(
        "--methods",
        type=lambda text: [m for m in text.split(",") if m],
        metavar="NAME,...",
        help="run only these methods of the spec (several runners may share one --out: each claims its runs)",
    )
    run_parser.add_argument(
        "--scenarios",
        type=lambda text: [s for s in text.split(",") if s],
        metavar="NAME,...",
        help="run only the runs in these scenarios of the spec",
    )
    rep = sub.add_parser("report", help="merge a results directory into leaderboard.json, a table and figures")
    rep.add_argument("results")
    rep.add_argument("--out", required=True, help="where leaderboard.json, leaderboard.md and figures/ go")
    rep.add_argument(
        "--add",
        action="append",
        default=[],
        metavar="RECORD.json",
        help="a record from elsewhere (e.g. `sbdata evaluate`) to merge beside the study's; repeatable",
    )


def run(args: argparse.Namespace) -> int:
    from sbdata.study.report import report
    from sbdata.study.spec import StudySpecError, read_spec

    if args.study_command == "run":
        from sbdata.study.runner import run_study  # the trainers: only when a study runs

        out = Path(args.out) if args.out else Path("runs") / f"study-{read_spec(args.spec).name}"
        if args.report and (problem := directory_problem(args.report)):  # found now, not after the study
            raise StudySpecError(f"--report {args.report}: {problem}")
        result = run_study(
            args.spec,
            out,
            workers=args.workers,
            backend=args.backend,
            ray_address=args.ray_address,
            progress=not args.quiet,
            methods=args.methods,
            amend=args.amend,
            scenarios=args.scenarios,
            device=args.device,
        )
        print(json.dumps(result, indent=2))
        for run_id in result["busy"]:
            print(f"run {run_id} was left to the runner that holds its claim ({out / 'runs' / (run_id + '.claim')})")
        if result["finished_elsewhere"]:
            print(f"finished by another runner sharing {out}: {', '.join(result['finished_elsewhere'])}")
        for run_id, error in result["failed"].items():
            print(f"run {run_id} failed twice: {error} (traceback in {out / 'records' / (run_id + '.failed.json')})")
        if args.report:
            summary = report(out, args.report)
            print((Path(args.report) / "leaderboard.md").read_text())
            print(f"figures: {', '.join(summary['figures'])}")
        return 1 if result["failed"] else 0
    summary = report(args.results, args.out, args.add)
    print((Path(args.out) / "leaderboard.md").read_text())
    if summary["rejected"]:
        print("rejected records:\n  " + "\n  ".join(summary["rejected"]))
    print(f"{summary['records']} records, {summary['entries']} entries; figures in {Path(args.out) / 'figures'}")
    return 0
