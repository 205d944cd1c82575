"""`sbdata floor` (a scenario's deterministic rows: the floor beside the schedule and min-action) and
`sbdata floor-search` (search the floor with CMA-ES, confirmed at grid fidelity)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sbdata.argtypes import SEED_MAX, HelpFormatter, int_in, positive_int
from sbdata.commands.env_args import add_env_arguments, env_config, env_flags


def add_parser(commands) -> None:
    """Add `sbdata floor` and `sbdata floor-search` to the subcommands `commands`."""
    fl = commands.add_parser(
        "floor",
        help="measure a scenario's energy floor (min-action day) beside the schedule baseline",
        description=(
            "Run the scenario's evaluation day under the schedule baselines and under min-action in the "
            "normal (310-355 K) and expanded (300 K, 290 K) water ranges, and print each day's cost split "
            "into fans, AHU thermal, pump and gas, with CO2 and comfort violations: the paper's Table 1 "
            "deterministic rows. Costs are true costs (USD/day)."
        ),
        formatter_class=HelpFormatter,
    )
    add_env_arguments(fl)
    fl.add_argument(
        "--date", metavar="YYYY-MM-DD", help="a day-sampling scenario's date (default: its first held-out one)"
    )
    fl.add_argument("--json", action="store_true", help="print the result as JSON")
    fl.set_defaults(run=run_floor)
    fs = commands.add_parser(
        "floor-search",
        help="search a scenario's energy floor with CMA-ES (24 hourly setpoint pairs), confirmed at grid fidelity",
        description=(
            "Search the cheapest open-loop schedule of 24 hourly (water, air) setpoint pairs for the scenario's "
            "evaluation day with CMA-ES at zone fidelity (a broad run, step size 0.4, then a local one, 0.1): once on "
            "cost alone, once with comfort violations no "
            "worse than the schedule's. min-action, the schedule and the best constant setpoints start the search, "
            "so it returns nothing worse. Both winners are rerun at grid fidelity beside min-action and the "
            "schedule. Writes floor/<scenario>-<digest>.json, which `sbdata floor`, the references and the "
            "'floor' policy read."
        ),
        formatter_class=HelpFormatter,
    )
    add_env_arguments(fs)
    fs.add_argument(
        "--generations", type=positive_int, default=150, metavar="N", help="CMA-ES generations per step size"
    )
    fs.add_argument("--popsize", type=positive_int, metavar="N", help="CMA-ES population (default: cma's, 15)")
    fs.add_argument(
        "--seed", type=int_in(1, SEED_MAX - 1), default=1, metavar="N",
        help="CMA-ES seed of the broad run (the local run takes N + 1; cma would take 0 as 'seed from the clock')",
    )  # fmt: skip
    fs.add_argument("--no-grid", action="store_true", help="skip the grid-fidelity confirmation")
    fs.add_argument(
        "--every-training-date", action="store_true",
        help="a day-sampling scenario: search every training date, not only the 7 its evaluations use (what its "
        "'floor' dataset needs); dates an earlier search finished with the same settings are kept",
    )  # fmt: skip
    fs.add_argument("--out", metavar="DIR", help="where floor/ goes (default: the cache, ~/.cache/sbdata)")
    fs.set_defaults(run=run_floor_search)


def run_floor(args: argparse.Namespace) -> int:
    """Run `sbdata floor`; returns the exit status."""
    from sbdata.floor import format_floor, measure_floor

    result = measure_floor(env_config(args), date=args.date)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(
        f"Energy floor of {result['scenario']} ({result['fidelity']} fidelity, physics {result['physics']}, "
        f"{'calibrated' if result['calibrated'] else 'uncalibrated'}), evaluation seed {result['evaluation_seed']}:"
    )
    print()
    print(format_floor(result))
    print()
    print(f"floor ({result['floor_row']}): ${result['floor_usd_per_day']:.2f}/day. {result['note']}.")
    search = f"sbdata floor-search {env_flags(args, fidelity=False)}"
    if result["searched"] is None:
        print(f"no searched floor for this building and day: min-action stands in (`{search}`)")
    for row in result["beats_the_floor"]:
        why = "the floor search missed it" if result["searched"] is not None else f"search the floor: `{search}`"
        print(f"warning: {row} costs less than the floor with comfort held: {why}")
    return 0


def run_floor_search(args: argparse.Namespace) -> int:
    """Run `sbdata floor-search`; returns the exit status."""
    from sbdata.floor_search import SearchSettings, run_floor_search
    from sbdata.scenarios import cache_dir

    config = env_config(args)
    if config.fidelity != "zone":
        raise ValueError("floor-search searches at zone fidelity and confirms at grid: leave out --fidelity")
    out = Path(args.out) if args.out else cache_dir()
    if args.every_training_date and not config.resolve().sample_days:
        raise ValueError(f"--every-training-date: {config.resolve().name} does not sample days (it has one start)")
    if config.resolve().sample_days:
        from sbdata.floor_search import DATE_SETTINGS, run_date_floor_search

        generations = args.generations if args.generations != 150 else DATE_SETTINGS.generations
        settings = SearchSettings(generations=generations, popsize=args.popsize, seed=args.seed)
        result = run_date_floor_search(
            config, out, settings, grid=not args.no_grid, progress=True, every_training_date=args.every_training_date
        )
        for date, r in result["dates"].items():
            d, s = r["constrained"]["day"], r["schedule"]
            print(
                f"{date}: floor ${d['total_cost_usd']:.2f} (comfort {d['comfort_violation_pct']:.1f}%), "
                f"schedule ${s['total_cost_usd']:.2f} ({s['comfort_violation_pct']:.1f}%)"
            )
        return 0
    settings = SearchSettings(generations=args.generations, popsize=args.popsize, seed=args.seed)
    result = run_floor_search(config, out, settings, grid=not args.no_grid, progress=True)
    days = config.resolve().days
    for kind in ("unconstrained", "constrained"):
        r = result[kind]
        d = r["day"]
        cost = d["total_cost_usd"]
        spent = f"${cost:.2f}/day" if days == 1 else f"${cost:.2f} over {days} days (${cost / days:.2f}/day)"
        line = f"{kind}: {spent}, comfort {d['comfort_violation_pct']:.2f}% (zone fidelity)"
        if "grid" in r:
            g = r["grid"]
            line += (
                f"; grid ${g['searched']['total_cost_usd']:.2f} (min-action ${g['min-action']['total_cost_usd']:.2f}, "
                f"schedule ${g['schedule']['total_cost_usd']:.2f})"
            )
        print(line)
    return 0
