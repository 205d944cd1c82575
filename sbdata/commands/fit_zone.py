"""`sbdata fit-zone`: fit a scenario's zone network to grid-fidelity runs and report it on held-out days."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sbdata.argtypes import HelpFormatter, non_negative_int, number


def add_parser(commands) -> None:
    """Add `sbdata fit-zone` to the subcommands `commands` (an argparse subparsers action)."""
    fz = commands.add_parser(
        "fit-zone",
        help="fit the zone fidelity of a scenario's plan to grid-fidelity runs (5-25 minutes a scenario at full size)",
        description=(
            "Record one grid-fidelity day per scenario from its reset field and one from a uniform 294 K "
            "start under four policies, fit the zone network to them, rerun each day at zone fidelity and "
            "report zone-temperature RMSE and daily cost and CO2 against the grid."
        ),
        formatter_class=HelpFormatter,
    )
    fz.add_argument(
        "scenarios", nargs="+", metavar="SCENARIO", help="scenarios sharing one plan (e.g. sb1-summer sb1-winter)"
    )
    fz.add_argument(
        "--out", metavar="DIR", help="where to write zone/ and reset/ (default: the cache, ~/.cache/sbdata)"
    )
    fz.add_argument("--work", metavar="DIR", help="keep recorded grid days here and reuse them")
    fz.add_argument(
        "--modes",
        type=non_negative_int,
        metavar="N",
        help="day-sampling scenarios: N modes a zone in the state (within-node patterns from grid snapshots; "
        "a second grid run of every fitting date; the network is written as the scenario's with zone_modes N, "
        "without the modes' cell weights, which stay in --work). Default: the scenario's zone_modes (2 for "
        "sb1-*-days, whose shipped networks `sbdata fit-zone sb1-<climate>-days` refits)",
    )
    fz.add_argument(
        "--excitation",
        action=argparse.BooleanOptionalAction,
        help="day-sampling scenarios: also fit on every fitting date under identification policies that offset "
        "each zone's thermostat at random, so neighbouring zones heat independently (a third grid run a date). "
        "Default: on for a network with modes (as the shipped 2-mode networks were fitted), else off",
    )
    fz.add_argument(
        "--projected",
        action="store_true",
        help="realistic day-sampling scenarios (sb1-realistic-<climate>-days): instead of fitting a network, "
        "project the grid's own system onto the network's nodes, walls by zone pair and 2 modes a zone "
        "(docs/validation.md), written as the scenario's zone model 'projected' with its reset states, and "
        "checked against the grid as a fitted network is",
    )
    fz.add_argument("--uncalibrated", action="store_true", help="fit the uncalibrated variant's plan")
    fz.add_argument("--plan-scale", type=number, metavar="S", help="linear scale of the generated plan (default 1.0)")
    fz.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run `sbdata fit-zone`; returns the exit status."""
    from sbdata.fit_zone import run_fit
    from sbdata.scenarios import cache_dir, get_scenario

    changes = {"calibrated": not args.uncalibrated}
    if args.plan_scale is not None:
        changes["plan_scale"] = args.plan_scale
    if args.modes is not None:
        changes["zone_modes"] = args.modes
    if args.projected:
        if args.modes or args.excitation or args.uncalibrated or args.plan_scale is not None:
            raise ValueError("--projected takes no --modes, --excitation, --uncalibrated or --plan-scale: the "
                             "projection has its own modes and is of the calibrated plan")  # fmt: skip
        changes = {"zone_model": "projected"}
    scenarios = [get_scenario(name, **changes) for name in args.scenarios]
    out = Path(args.out) if args.out else cache_dir()
    if args.projected:
        from sbdata.fit_zone import run_projection
        from sbdata.scenarios import SCENARIOS

        if not all(s.sample_days for s in scenarios):
            raise ValueError("--projected builds day-sampling scenarios' models (sb1-realistic-<climate>-days)")
        for sc in scenarios:
            weeks = [w.replace(zone_model="projected") for w in SCENARIOS.values() if w.zone_network == sc.name]
            report = run_projection(sc, weeks[0] if weeks else None, out, Path(args.work) if args.work else None)
            print(json.dumps({k: v for k, v in report.items() if k not in ("days", "week")}, indent=2))
        return 0
    sampled = [s for s in scenarios if s.sample_days]
    if sampled:
        from sbdata.fit_zone import run_fit_days
        from sbdata.scenarios import SCENARIOS

        if len(sampled) != len(scenarios):
            raise ValueError("fit day-sampling scenarios (sb1-*-days) on their own: they fit across many days")
        for sc in sampled:
            weeks = [w for w in SCENARIOS.values() if w.zone_network == sc.name]
            work = Path(args.work) if args.work else None
            week = weeks[0].replace(zone_modes=sc.zone_modes) if weeks else None
            excitation = bool(sc.zone_modes) if args.excitation is None else args.excitation
            report = run_fit_days(sc, week, out, work, excitation=excitation)
            print(json.dumps({k: v for k, v in report.items() if k != "days"}, indent=2))
        return 0
    if any(s.zone_modes for s in scenarios) or args.excitation:
        raise ValueError("--modes and --excitation fit day-sampling scenarios (sb1-*-days) only")
    report = run_fit(scenarios, out, Path(args.work) if args.work else None, progress=True)
    print(json.dumps(report, indent=2))
    return 0
