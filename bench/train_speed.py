"""Trainer speed on one torch thread: gradient updates per second per algorithm, and the share of an
online SAC iteration spent outside updates (collection, evaluation, logging).

    python bench/train_speed.py                 # generates sbdata/sb1-summer's schedule and random datasets if missing
    python bench/train_speed.py --updates 500
    python bench/train_speed.py --only-sac      # SAC: d3rlpy's batches, array batches, bf16 autocast, side by side

bf16: every update under `torch.autocast("cpu", torch.bfloat16)` (matmuls in bfloat16 on CPUs with
AVX-512 BF16 / AMX, weights and optimiser state in float32). The trainers do not use it: a speed-up
counts only once converged costs are shown not to move (issue 14).

Batches: d3rlpy's `sample_transition_batch` builds a Python object per row; the trainers gather the same
rows from arrays (`sbdata.train.batches.ArrayReplay`, the same bits and draws). Both are timed here.

Batches of 256 from a 50,000-transition buffer (schedule + random), 256x256 networks, as the trainers use.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from sbdata.d3rlpy_support import import_d3rlpy
from sbdata.machine import cpu_model
from sbdata.train.batches import ArrayReplay
from sbdata.train.common import set_threads
from sbdata.train.offline import OfflineTrainConfig, build_algo, dataset_buffer
from sbdata.train.online import SACTrainConfig, train_sac


def updates_per_second(algorithm: str, buffer, n: int, bf16: bool = False, arrays: bool = True) -> float:
    import contextlib

    import torch

    d3rlpy = import_d3rlpy()
    from d3rlpy.algos.utility import build_scalers_with_transition_picker
    from d3rlpy.models.encoders import VectorEncoderFactory

    if algorithm == "sac":
        enc = VectorEncoderFactory([256, 256])
        algo = d3rlpy.algos.SACConfig(batch_size=256, actor_encoder_factory=enc, critic_encoder_factory=enc).create()
    else:
        algo = build_algo(OfflineTrainConfig(algorithm=algorithm))
        build_scalers_with_transition_picker(algo, buffer)
    algo.build_with_dataset(buffer)
    batches = ArrayReplay(buffer.episodes) if arrays else buffer
    cast = torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()
    with cast:
        for _ in range(10):
            algo.update(batches.sample_transition_batch(256))
        t = time.perf_counter()
        for _ in range(n):
            algo.update(batches.sample_transition_batch(256))
        return n / (time.perf_counter() - t)


def sampling_ms(batches, n: int = 200) -> float:
    """Milliseconds per batch of 256."""
    t = time.perf_counter()
    for _ in range(n):
        batches.sample_transition_batch(256)
    return 1e3 * (time.perf_counter() - t) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("--iterations", type=int, default=5, help="SAC iterations for the time split")
    parser.add_argument("--only-sac", action="store_true", help="only SAC's updates/s, float32 against bf16")
    args = parser.parse_args()
    import_d3rlpy()
    set_threads(1)
    buffer, _ = dataset_buffer(OfflineTrainConfig(dataset="schedule:0.5,random:0.5", total_transitions=50_000))
    print(f"machine: {cpu_model()}; torch threads 1; batch 256; 256x256 networks")
    d3rlpy_ms, arrays_ms = sampling_ms(buffer), sampling_ms(ArrayReplay(buffer.episodes))
    print(f"a batch of 256: d3rlpy {d3rlpy_ms:.2f} ms, arrays {arrays_ms:.3f} ms ({d3rlpy_ms / arrays_ms:.0f}x)")
    print("| algorithm | updates/s (sampling included) |")
    print("|---|---|")
    plain = updates_per_second("sac", buffer, args.updates, arrays=False)
    fp32, bf16 = updates_per_second("sac", buffer, args.updates), updates_per_second("sac", buffer, args.updates, True)
    print(f"| sac, d3rlpy's batches | {plain:.1f} |")
    print(f"| sac, array batches (the trainers) | {fp32:.1f} ({fp32 / plain:.2f}x) |")
    print(f"| sac, array batches, bf16 autocast | {bf16:.1f} ({bf16 / plain:.2f}x) |")
    if args.only_sac:
        return
    for algorithm in ("cql", "iql", "td3bc", "bc"):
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
