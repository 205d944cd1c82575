"""`sbdata evaluate POLICY`: score any agent on a scenario's evaluation day and held-out days (`sbdata.scoring`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sbdata.argtypes import HelpFormatter, number, positive_int
from sbdata.commands.env_args import add_env_arguments, env_config
from sbdata.device import DEVICE_HELP, device_argument, resolve_device


def add_parser(commands) -> None:
    """Add `sbdata evaluate` to the subcommands `commands` (an argparse subparsers action)."""
    ev = commands.add_parser(
        "evaluate",
        help="score any agent on a scenario's evaluation day and held-out days, and write its record",
        description=(
            "Run POLICY deterministically on the scenario's evaluation day (occupancy seed 17321) and on N held-out "
            "occupancy seeds, score each day against its floor, schedule and random days, print the cost split, "
            "comfort and gap to the floor, and write a record (eval/record.schema.json) that `sbdata study report "
            "--add` merges into a leaderboard. POLICY: a built-in policy name (schedule, min-action, random, sac, "
            "constant with --water K --air K, ...), a d3rlpy .d3 file, a stable-baselines3 .zip, a policy folder "
            "with a card.json, or module:callable (or path/to/file.py:callable) mapping one observation (F,) to one "
            "action (2,) in [-1, 1]. .d3 and .zip files are pickles: evaluate only files you trust."
        ),
        formatter_class=HelpFormatter,
    )
    ev.add_argument("policy", metavar="POLICY")
    add_env_arguments(ev)
    ev.add_argument("--observation", choices=("sbsim", "fourier"), default="sbsim", help="observation set")
    ev.add_argument("--held-out", type=positive_int, default=10, metavar="N", help="held-out occupancy seeds")
    ev.add_argument("--water", type=number, metavar="K", help="the 'constant' policy's boiler water setpoint")
    ev.add_argument("--air", type=number, metavar="K", help="the 'constant' policy's AHU supply-air setpoint")
    ev.add_argument("--name", help="the agent's name in the leaderboard (default: the file or callable name)")
    ev.add_argument(
        "--out", metavar="RECORD.json", help="where to write the record (default: runs/evaluate/<run id>.json)"
    )
    ev.add_argument("--json", action="store_true", help="print the record as JSON")
    ev.add_argument(
        "--device",
        type=device_argument,
        default="cpu",
        help=f"{DEVICE_HELP} (a file's or a policy folder's networks; the built-in policies run on the CPU)",
    )
    ev.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run `sbdata evaluate`; returns the exit status."""
    from dataclasses import replace

    from sbdata.agents import load_agent
    from sbdata.env import EnvCore
    from sbdata.jsonfiles import write_json
    from sbdata.scoring import evaluate_agent, format_record

    config = replace(env_config(args), observation=args.observation)
    if args.out is not None:
        if Path(args.out).is_dir():
            raise ValueError(
                f"--out {args.out!r} is a directory: give the record's file name, e.g. {args.out}/agent.json"
            )
        if not Path(args.out).resolve().parent.is_dir():
            raise ValueError(f"cannot write --out {args.out!r}: its directory does not exist")
    n_features = EnvCore(config, batch=1).observation_space.shape[0]
    setpoints = None if args.water is None and args.air is None else (args.water, args.air)
    agent = load_agent(args.policy, config, n_features, setpoints, resolve_device(args.device))
    if args.name:
        agent.name = args.name
    record = evaluate_agent(agent, config, args.held_out, progress=sys.stderr.isatty())
    out = Path(args.out) if args.out else Path("runs") / "evaluate" / f"{record['run']['run_id']}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, record)
    if args.json:
        print(json.dumps(record, indent=2))
    else:
        print(format_record(record))
        print(f"record: {out} (merge it with `sbdata study report RESULTS --add {out}`)")
    return 0
