"""One run of a study: trained in a run directory, and its JSON record; the claim that keeps two runners off it.

Both backends train through `train_run`: the local one in `<out>/runs/<id>/`, a Ray task in a scratch folder
of its own (`sbdata.study.ray_backend`), whose files the driver then writes under `--out`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import sbdata
from sbdata.datasets.locks import dataset_checksums
from sbdata.jsonfiles import read_jsonl
from sbdata.study.spec import RunSpec

TIME_PARTS = ("collect_s", "update_s", "eval_s")  # an iteration's own seconds in metrics.jsonl


@contextmanager
def claim(path: Path) -> Iterator[bool]:
    """Hold an exclusive lock on `path` while the block runs: True, or False when another process holds it
    (the lock goes with the process, so a killed runner frees its runs). Without fcntl (Windows): True."""
    try:
        import fcntl
    except ImportError:
        yield True
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def run_datasets(run: RunSpec) -> set[str]:
    """The ids of the datasets `run` draws its initial buffer or its dataset from (none for an empty buffer)."""
    from sbdata.train.buffers import parse_mix

    mix = run.params.get("buffer", run.params.get("dataset"))
    if not mix:
        return set()
    sources = parse_mix(mix, run.scenario, run.params.get("total", 50_000), env=run.train_config().env)
    return {s.dataset_id for s in sources}


def train_run(
    run_dict: dict, run_dir: Path, on_checkpoint: Callable[[int], None] | None = None, device: str = "cpu"
) -> dict:
    """Train (or resume) the run `run_dict` (`RunSpec.to_dict`) in `run_dir` on torch `device` (`sbdata.device`;
    not part of the run's id, its summary records it); returns its record.

    `on_checkpoint(iteration)`: see `train_sac` (offline runs keep no checkpoint)."""
    from sbdata.train.offline import train_offline
    from sbdata.train.online import train_sac

    run = RunSpec(**{k: v for k, v in run_dict.items() if k != "run_id"})
    cfg = run.train_config()
    clock = time.perf_counter()
    if run.algorithm == "sac":
        summary = train_sac(cfg, run_dir, on_checkpoint=on_checkpoint, device=device)
    else:
        summary = train_offline(cfg, run_dir, device=device)
    metrics = read_jsonl(run_dir / "metrics.jsonl", "training metrics")
    return {
        "run": run.to_dict(),
        "status": "ok",
        "environment": summary["environment"],
        "effective_gamma": cfg.effective_gamma,
        "summary": summary,
        "curve": [
            {"iteration": m["iteration"], "total_cost_usd": m["eval"]["total_cost_usd"], "temperature": m.get("temp")}
            for m in metrics
            if "eval" in m
        ],
        "datasets": dataset_checksums(summary),
        "wall_time_s": time.perf_counter() - clock,
        # A resumed run's wall time covers its last process only; its iterations' own times cover them all.
        "train_time_s": sum(m.get(part, 0.0) for m in metrics for part in TIME_PARTS),
        "sbdata_version": sbdata.__version__,
    }
