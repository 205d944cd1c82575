"""Vector-env speed by numba threading setup, on an idle machine and next to busy processes.

    python bench/threads_under_load.py                     # B = 256 and 1024, 0 and 1 competing processes
    python bench/threads_under_load.py --kind env --competitors 1 2

Every configuration runs in a fresh process (a threading layer is chosen at the first parallel launch):
the threads sbdata's batch kernels use (`SBDATA_NUM_THREADS`), numba's threading layer
(`NUMBA_THREADING_LAYER`: omp is GNU OpenMP, numba's pick here; workqueue is numba's own) and OpenMP's
wait policy (sbdata sets passive unless OMP_WAIT_POLICY is set). A competitor (`--kind`) is a Python
process spinning on one core, standing in for a trainer or a study worker, or another vector env of
256 buildings with the same threading setup. Figures are whole 288-step episodes with random actions,
the best of `--repeats`; the last column divides by one thread on the same machine state, measured in
the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CONFIGS = [  # (label, environment)
    ("1 thread", {"SBDATA_NUM_THREADS": "1"}),
    ("2 threads, sbdata's default (OMP_WAIT_POLICY passive)", {"SBDATA_NUM_THREADS": "2"}),
    (
        "2 threads, OMP_WAIT_POLICY=active (OpenMP's spinning waits)",
        {"SBDATA_NUM_THREADS": "2", "OMP_WAIT_POLICY": "active"},
    ),
    ("2 threads, workqueue layer", {"SBDATA_NUM_THREADS": "2", "NUMBA_THREADING_LAYER": "workqueue"}),
]

MEASURE = """
import json, sys, time
import numpy as np
import numba
from sbdata.env import SB1VectorEnv
from sbdata.sim.jit import kernel_threads
batch, repeats = int(sys.argv[1]), int(sys.argv[2])
env = SB1VectorEnv(num_envs=batch)
actions = np.random.default_rng(0).uniform(-1, 1, (288, batch, 2)).astype(np.float32)
env.reset(seed=0); env.step(actions[0])
best = 0.0
for r in range(repeats):
    t = time.perf_counter()
    env.reset(seed=1000 * r)
    for a in actions:
        env.step(a)
    best = max(best, 288 * batch / (time.perf_counter() - t))
layer = numba.threading_layer() if batch >= 32 and kernel_threads() > 1 else "serial"
print(json.dumps({"env_steps_per_s": best, "layer": layer, "threads": kernel_threads()}))
"""


ENV_LOOP = """
import numpy as np
from sbdata.env import SB1VectorEnv
env = SB1VectorEnv(num_envs=256)
env.reset(seed=0)
while True:
    for _ in range(288):
        env.step(np.zeros((256, 2)))
    env.reset()
"""


def measure(env: dict, batch: int, repeats: int, competitors: int, kind: str) -> dict:
    """One configuration in a fresh process, next to `competitors` busy processes of `kind`: "spin" (one core
    each) or "env" (another vector env of 256 buildings, with the same threading setup)."""
    code = "while True: pass" if kind == "spin" else ENV_LOOP
    spinners = [
        subprocess.Popen([sys.executable, "-c", code], env={**os.environ, **env}, stderr=subprocess.DEVNULL)
        for _ in range(competitors)
    ]
    try:
        out = subprocess.run(
            [sys.executable, "-c", MEASURE, str(batch), str(repeats)],
            env={**os.environ, **env},
            capture_output=True,
            text=True,
            check=True,
        )
    finally:
        for p in spinners:
            p.kill()
            p.wait()
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batches", type=int, nargs="+", default=[256, 1024])
    parser.add_argument("--competitors", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--kind", choices=("spin", "env"), default="spin", help="competitors: a spinning core, or another vector env"
    )
    args = parser.parse_args()
    print(f"{os.cpu_count()} CPUs; each row a fresh process; best of {args.repeats} episodes")
    print(f"competitors: {args.kind}")
    print("| B | competing processes | setup | env-steps/s | × 1 thread |")
    print("|---|---|---|---|---|")
    for batch in args.batches:
        for competitors in args.competitors:
            base = None
            for label, env in CONFIGS:
                r = measure(env, batch, args.repeats, competitors, args.kind)
                base = base or r["env_steps_per_s"]
                print(
                    f"| {batch} | {competitors} | {label} ({r['layer']}, {r['threads']}) | "
                    f"{r['env_steps_per_s']:,.0f} | {r['env_steps_per_s'] / base:.2f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
