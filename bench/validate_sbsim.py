"""Replay every sbsim reference run and print sbdata's errors beside sbsim's own seed-to-seed spread.

    python bench/validate_sbsim.py [--reference ../shared/reference/sbsim] [--weather ../shared/data]
                                   [--runs R1_summer_min_action ...] [--json out.json]

Zone-temperature errors are over all 288 x 126 post-solve zone means (K); costs and carbon are
relative errors of the day's totals. For the runs recorded with another shuffle seed, the spread
columns are sbsim against itself (base run vs the `_shuffleseed6` run).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from sbdata.sim.reference import compare, load_run, replay_run, run_names, sbsim_spread

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = (
    "zone_t_median_k",
    "zone_t_p99_k",
    "zone_t_max_k",
    "modes_equal",
    "iterations_equal",
    "electricity_cost_capped_usd_rel",
    "electricity_cost_usd_rel",
    "gas_cost_usd_rel",
    "co2_capped_kg_rel",
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--reference", type=Path, default=ROOT.parent / "shared/reference/sbsim")
    parser.add_argument("--weather", type=Path, default=ROOT.parent / "shared/data")
    parser.add_argument("--runs", nargs="*", help="run names (default: every base run)")
    parser.add_argument("--json", type=Path, help="write all figures to this file")
    args = parser.parse_args()
    for name, folder in (("--reference", args.reference), ("--weather", args.weather)):
        if not folder.is_dir():
            parser.error(f"{name}: no folder {folder} (the sbsim reference runs are in ../shared/, not shipped)")
    names = args.runs or [n for n in run_names(args.reference) if "shuffleseed" not in n]
    results = {}
    print("run".ljust(40) + " ".join(c[:14].rjust(14) for c in COLUMNS) + "  wall_s")
    for name in names:
        run = load_run(args.reference, name)
        start = time.perf_counter()
        ours = replay_run(run, args.reference, args.weather)
        wall = time.perf_counter() - start
        errors = compare(ours, run.arrays)
        results[name] = {"errors": errors, "wall_s": wall}
        print(name.ljust(40) + " ".join(f"{errors[c]:14.4g}" for c in COLUMNS) + f"  {wall:6.1f}", flush=True)
        seed_run = args.reference / f"{name}_shuffleseed6.npz"
        if seed_run.exists():
            spread = sbsim_spread(run, load_run(args.reference, seed_run.stem))
            results[name]["sbsim_seed_spread"] = spread
            print("  sbsim seed 5 vs 6".ljust(40) + " ".join(f"{spread[c]:14.4g}" for c in COLUMNS), flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
