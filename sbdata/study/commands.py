"""`sbdata study run SPEC`, `sbdata study plan SPEC`, `sbdata study report DIR` and `sbdata study residual MODEL`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sbdata.argtypes import positive_int
from sbdata.device import DEVICE_HELP, device_argument
from sbdata.jsonfiles import directory_problem, write_json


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
    plan = sub.add_parser("plan", help="check a spec and list its runs (ids, settings) without running anything")
    plan.add_argument("spec", help="study spec, e.g. eval/residual.toml")
    plan.add_argument("--json", action="store_true", help="the runs as JSON (RunSpec.to_dict) instead of a table")
    res = sub.add_parser(
        "residual",
        help="a trained SAC model's evaluation day beside the floor's: setpoints, distance, saturation, swap costs",
    )
    res.add_argument("model", help="a run's final.d3, a run folder holding it, or a policy folder with a card.json")
    res.add_argument("--scenario", help="the scenario (default: the one in the run's config.json or the card)")
    res.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="an env keyword over the model's own, e.g. reset='\"conditioned\"' or water_bounds_k='[310, 365]'; "
        "repeatable",
    )
    res.add_argument("--samples", type=positive_int, default=32, help="stochastic samples a step (default 32)")
    res.add_argument("--seed", type=int, default=0, help="the torch generator seed of the samples (default 0)")
    res.add_argument("--out", metavar="JSON", help="write the whole diagnosis (per-step rows included) here")
    res.add_argument("--markdown", metavar="MD", help="write the short table here too")
    res.add_argument("--device", type=device_argument, default="cpu", help=DEVICE_HELP)
    rer = sub.add_parser(
        "rereference",
        help="re-score a results directory's finished records against the floors this sbdata measures now",
        description="A run fixes its references (floor, schedule, random) when it starts. After a floor is searched "
        "and shipped for its environment, this scores every finished record's best, last and converged "
        "evaluations again against the references measured now (the costs are unchanged; gaps and scores are "
        "linear in the references), keeps what each was measured against under 'rereferenced', and does the same "
        "to the run folders still there. Then `sbdata study report` rebuilds the leaderboard.",
    )
    rer.add_argument("results", help="a study results directory (with records/)")
    rer.add_argument("--dry-run", action="store_true", help="measure and list the changes, write nothing")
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

    if args.study_command == "plan":
        return plan(args)
    if args.study_command == "residual":
        return residual(args)
    if args.study_command == "rereference":
        return rereference_command(args)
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


def rereference_command(args: argparse.Namespace) -> int:
    from sbdata.study.rereference import rereference

    changes = rereference(Path(args.results), dry_run=args.dry_run)
    verb = "would re-score" if args.dry_run else "re-scored"
    for c in changes:
        print(f"{verb} {c['run_id']}: floor {c['floor_policy_was']} ${c['floor_usd_was']:.2f} -> "
              f"{c['floor_policy']} ${c['floor_usd']:.2f}")  # fmt: skip
    print(f"{len(changes)} record(s) {verb}; the others already have this sbdata's references")
    return 0


def plan(args: argparse.Namespace) -> int:
    """`sbdata study plan SPEC`: the spec read and checked as `study run` reads it, and its runs listed."""
    from sbdata.study.spec import read_spec

    spec = read_spec(args.spec)
    runs = spec.runs()
    if args.json:
        print(json.dumps([r.to_dict() for r in runs], indent=2))
        return 0
    print(f"study {spec.name}: {len(runs)} runs (spec sha256 {spec.sha256[:12]})")
    for r in runs:
        env, params = r.env_settings()
        print(f"  {r.run_id}  {r.algorithm} {r.scenario} seed {r.seed} {json.dumps(params)} env {json.dumps(env)}")
    return 0


def residual(args: argparse.Namespace) -> int:
    """`sbdata study residual MODEL`: `sbdata.study.residual_day.diagnose`, its table printed."""
    from sbdata.device import resolve_device
    from sbdata.study.residual import markdown
    from sbdata.study.residual_day import ResidualError, diagnose

    env = {}
    for item in args.env:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ResidualError(f"--env {item!r}: give KEY=JSON")
        try:
            env[key] = json.loads(value)
        except ValueError as exc:
            raise ResidualError(f"--env {item!r}: the value is not JSON ({exc})") from None
    report = diagnose(args.model, args.scenario, env, args.samples, args.seed, resolve_device(args.device))
    table = markdown(report)
    if args.out:
        write_json(Path(args.out), report)
    if args.markdown:
        Path(args.markdown).write_text(table)
    print(table)
    return 0
