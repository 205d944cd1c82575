"""Dataset generation speed: 1,000 schedule episodes (288,000 transitions) of sb1-summer, zone fidelity.

    python bench/dataset_speed.py                 # target: under 60 s on the project machine
    python bench/dataset_speed.py --episodes 200

Prints the rollout (vector env + policy), the Minari write and the hashing separately; the dataset is
written to a temporary Minari root and removed.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from sbdata.datasets.generate import rollout, write_minari
from sbdata.datasets.locks import array_digests
from sbdata.datasets.recipes import Recipe
from sbdata.machine import cpu_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--policy", default="schedule")
    args = parser.parse_args()
    recipe = Recipe(
        id=f"sbdata/sb1-summer/{args.policy}-v999",
        scenario="sb1-summer",
        policy=args.policy,
        episodes=args.episodes,
        seed=0,
        description="benchmark",
    )
    with tempfile.TemporaryDirectory() as root:
        os.environ["MINARI_DATASETS_PATH"] = root
        t0 = time.perf_counter()
        episodes = rollout(recipe)
        t1 = time.perf_counter()
        path = write_minari(recipe, episodes)
        t2 = time.perf_counter()
        array_digests(episodes)
        t3 = time.perf_counter()
        size = sum(p.stat().st_size for p in Path(path).rglob("*") if p.is_file()) / 1e6
    n = args.episodes * 288
    print(f"machine: {cpu_model()}, {os.cpu_count()} CPUs")
    print(f"{args.episodes} {args.policy} episodes ({n:,} transitions): total {t3 - t0:.1f} s")
    print(f"  rollout {t1 - t0:.1f} s ({n / (t1 - t0):,.0f} transitions/s)")
    print(f"  minari write {t2 - t1:.1f} s ({size:.0f} MB), hashing {t3 - t2:.1f} s")


if __name__ == "__main__":
    main()
