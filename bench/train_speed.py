"""Trainer speed on one torch thread: gradient updates per second per algorithm, and the share of an
online SAC iteration spent outside updates (collection, evaluation, logging).

    python bench/train_speed.py                 # needs sbdata/sb1-summer/schedule-v1 and random-v1 installed
    python bench/train_speed.py --updates 500

Batches of 256 from a 50,000-transition buffer (schedule + random), 256x256 networks, as the trainers use.
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

from sbdata.train.common import quiet_d3rlpy, set_threads
from sbdata.train.offline import OfflineTrainConfig, build_algo, dataset_buffer
from sbdata.train.online import SACTrainConfig, train_sac


def updates_per_second(algorithm: str, buffer, n: int) -> float:
    import d3rlpy
    from d3rlpy.algos.utility import build_scalers_with_transition_picker
    from d3rlpy.models.encoders import VectorEncoderFactory

    if algorithm == "sac":
        enc = VectorEncoderFactory([256, 256])
        algo = d3rlpy.algos.SACConfig(batch_size=256, actor_encoder_factory=enc, critic_encoder_factory=enc).create()
    else:
        algo = build_algo(OfflineTrainConfig(algorithm=algorithm))
        build_scalers_with_transition_picker(algo, buffer)
    algo.build_with_dataset(buffer)
    for _ in range(10):
        algo.update(buffer.sample_transition_batch(256))
    t = time.perf_counter()
    for _ in range(n):
        algo.update(buffer.sample_transition_batch(256))
    return n / (time.perf_counter() - t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("--iterations", type=int, default=5, help="SAC iterations for the time split")
    args = parser.parse_args()
    quiet_d3rlpy()
    set_threads(1)
    buffer, _ = dataset_buffer(OfflineTrainConfig(dataset="schedule:0.5,random:0.5", total_transitions=50_000))
    print(f"machine: {platform.processor() or platform.machine()}; torch threads 1; batch 256; 256x256 networks")
    print("| algorithm | updates/s (sampling included) |")
    print("|---|---|")
    for algorithm in ("sac", "cql", "iql", "td3bc", "bc"):
        n = args.updates if algorithm != "cql" else max(args.updates // 5, 20)
        print(f"| {algorithm} | {updates_per_second(algorithm, buffer, n):.1f} |")
    with tempfile.TemporaryDirectory() as run:
        cfg = SACTrainConfig(iterations=args.iterations, eval_every=1, checkpoint_every=args.iterations)
        t = time.perf_counter()
        train_sac(cfg, Path(run) / "sac")
        total = time.perf_counter() - t
        metrics = [json.loads(x) for x in (Path(run) / "sac" / "metrics.jsonl").read_text().splitlines()][1:]
    update = sum(m["update_s"] for m in metrics)
    collect = sum(m["collect_s"] for m in metrics)
    evaluate = sum(m["eval_s"] for m in metrics)
    per_it = (collect + update + evaluate) / len(metrics)
    print(
        f"SAC iteration (collect 288 + 200 updates, evaluation every iteration): {per_it:.2f} s; "
        f"outside updates {100 * (collect + evaluate) / (collect + update + evaluate):.1f}% "
        f"(collect {collect / len(metrics):.2f} s, eval {evaluate / len(metrics):.2f} s); "
        f"run with setup and floor measurement {total:.1f} s"
    )
    default = (collect + evaluate / 5) / (collect + update + evaluate / 5)
    print(f"with the default evaluation every 5 iterations: outside updates {100 * default:.1f}%")


if __name__ == "__main__":
    main()
