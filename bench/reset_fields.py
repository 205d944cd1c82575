"""Cell-temperature distributions of the scenarios' reset fields (grid fidelity): air cells and walls.

    python bench/reset_fields.py                       # every scenario, both reset kinds
    python bench/reset_fields.py --scenarios sb1-winter --resets operational

Fields come from the cache (`~/.cache/sbdata/reset/`) or are computed (an operational spin-up is two
weeks of grid steps, a few minutes). Prints one Markdown row per field: percentiles (K), the share of
air cells above 300 K and below 290 K, and the zone means' range.
"""

from __future__ import annotations

import argparse

import numpy as np

from sbdata.scenarios import SCENARIOS, build, get_scenario, grid_reset_field


def row(name: str, reset: str) -> str:
    sc = get_scenario(name, reset=reset)
    field = grid_reset_field(sc, progress=True)
    fp = build(sc, fidelity="grid").floorplan
    air = field[fp.zone_id >= 0]
    walls = field[(fp.zone_id < 0) & ~fp.exterior]
    zone = np.array([field[fp.zone_id == z].mean() for z in range(fp.n_zones)])
    p = np.percentile
    return (
        f"| {name} | {reset} | {air.min():.1f} / {p(air, 1):.1f} / {p(air, 50):.1f} / {p(air, 99):.1f} / "
        f"{air.max():.1f} | {100 * (air > 300).mean():.1f}% | {100 * (air < 290).mean():.1f}% | "
        f"{p(walls, 1):.1f} / {p(walls, 50):.1f} / {p(walls, 99):.1f} | {zone.min():.2f}-{zone.max():.2f} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--resets", nargs="+", default=["operational", "conditioned"])
    args = parser.parse_args()
    print(
        "| scenario | reset field | air cells K: min / p1 / median / p99 / max | air > 300 K | air < 290 K "
        "| walls K: p1 / median / p99 | zone means K |"
    )
    print("|---|---|---|---|---|---|---|")
    for name in args.scenarios:
        for reset in args.resets:
            print(row(name, reset), flush=True)


if __name__ == "__main__":
    main()
