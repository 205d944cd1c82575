"""`sbdata study run SPEC`: expand a spec into runs and execute them, resumably, locally or on Ray.

A results directory holds `study.json` (the spec's name and sha256), a copy of the spec, `runs/<id>/`
(each trainer's run directory) and `records/<id>.json` (one JSON record per finished run). Rerunning
skips finished runs and resumes unfinished ones from their checkpoints; a run that fails is retried
once, then reported in `records/<id>.failed.json`. A directory made by another spec is refused.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from tqdm import tqdm

import sbdata
from sbdata.study.spec import ENV_AXES, RunSpec, StudySpec, StudySpecError, read_spec

RETRIES = 1


def _config(run: RunSpec):
    from sbdata.train.offline import OfflineTrainConfig
    from sbdata.train.online import SACTrainConfig

    env = dict(run.env)
    params = dict(run.params)
    for key in ENV_AXES:
        if key in params:
            env[key] = params.pop(key)
    b = run.budget
    if run.algorithm == "sac":
        return SACTrainConfig(
            scenario=run.scenario,
            env=env,
            seed=run.seed,
            iterations=b["iterations"],
            updates_per_iteration=b["updates_per_iteration"],
            eval_every=b["eval_every"],
            batch_size=b["batch_size"],
            checkpoint_every=max(1, min(10, b["iterations"])),
            **params,
        )
    total = params.pop("total", 50_000)
    return OfflineTrainConfig(
        algorithm=run.algorithm,
        scenario=run.scenario,
        env=env,
        seed=run.seed,
        updates=b["offline_updates"],
        eval_every=b["offline_eval_every"],
        batch_size=b["batch_size"],
        total_transitions=total,
        **params,
    )


def dataset_checksums(summary: dict) -> dict:
    """sha256 of main_data.hdf5 of every dataset a run drew from, from the catalogue's locks."""
    from sbdata.datasets import get_recipe
    from sbdata.datasets.locks import read_lock

    sources = summary.get("initial_buffer") or summary.get("dataset") or {}
    out = {}
    for dataset_id in sources:
        try:
            out[dataset_id] = read_lock(get_recipe(dataset_id))["files"]["data/main_data.hdf5"]["sha256"]
        except (ValueError, KeyError):
            out[dataset_id] = None
    return out


def execute_run(run_dict: dict, out_dir: str) -> dict:
    """Train one run (in a worker process) and write its record; returns the record."""
    from sbdata.train.offline import train_offline
    from sbdata.train.online import train_sac

    run = RunSpec(**{k: v for k, v in run_dict.items() if k != "run_id"})
    out = Path(out_dir)
    cfg = _config(run)
    clock = time.perf_counter()
    run_dir = out / "runs" / run.run_id
    summary = train_sac(cfg, run_dir) if run.algorithm == "sac" else train_offline(cfg, run_dir)
    record = {
        "run": run.to_dict(),
        "status": "ok",
        "effective_gamma": cfg.effective_gamma,
        "summary": summary,
        "curve": [
            {"iteration": m["iteration"], "total_cost_usd": m["eval"]["total_cost_usd"]}
            for m in (json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines() if x.strip())
            if "eval" in m
        ],
        "datasets": dataset_checksums(summary),
        "wall_time_s": time.perf_counter() - clock,
        "sbdata_version": sbdata.__version__,
    }
    path = out / "records" / f"{run.run_id}.json"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)
    return record


def _guarded(run_dict: dict, out_dir: str) -> dict:
    """`execute_run` with the trainer's one torch thread and failures returned, not raised."""
    from sbdata.train.common import set_threads

    set_threads(1)
    try:
        return execute_run(run_dict, out_dir)
    except Exception as exc:  # a worker reports every failure to the parent
        return {
            "run": run_dict,
            "status": "failed",
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
        }


def prepare(spec_path: str | Path, out_dir: str | Path) -> tuple[StudySpec, Path]:
    """Check the spec and the results directory (refusing one made by another spec)."""
    spec = read_spec(spec_path)
    out = Path(out_dir)
    marker = out / "study.json"
    if marker.exists():
        old = json.loads(marker.read_text())
        if old.get("spec_sha256") != spec.sha256:
            raise StudySpecError(
                f"results directory {out} holds study {old.get('name')!r} from another spec "
                f"(sha256 {old.get('spec_sha256', '?')[:12]}…); use a new directory"
            )
    else:
        (out / "records").mkdir(parents=True, exist_ok=True)
        shutil.copyfile(spec_path, out / "spec.toml")
        marker.write_text(json.dumps({"name": spec.name, "spec_sha256": spec.sha256}, indent=2) + "\n")
    (out / "records").mkdir(parents=True, exist_ok=True)
    ensure_datasets(spec)
    return spec, out


def ensure_datasets(spec: StudySpec) -> list[str]:
    """Generate (from their recipes) the datasets the runs draw from that are not installed yet."""
    from sbdata.datasets import dataset_dir, generate, get_recipe
    from sbdata.train.buffers import parse_mix

    needed = set()
    for run in spec.runs():
        mix = run.params.get("buffer", run.params.get("dataset"))
        if mix:
            needed |= {s.dataset_id for s in parse_mix(mix, run.scenario, run.params.get("total", 50_000))}
    made = []
    for dataset_id in sorted(needed):
        if not (dataset_dir(dataset_id) / "data" / "metadata.json").exists():
            generate(get_recipe(dataset_id))
            made.append(dataset_id)
    return made


def run_study(
    spec_path: str | Path,
    out_dir: str | Path,
    workers: int = 2,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
) -> dict:
    """Run every unfinished run of the spec; returns counts of done, skipped and failed runs."""
    spec, out = prepare(spec_path, out_dir)
    runs = spec.runs()
    pending = [r for r in runs if not (out / "records" / f"{r.run_id}.json").exists()]
    failed: dict[str, dict] = {}
    attempts = {r.run_id: 0 for r in pending}
    todo = list(pending)
    bar = tqdm(total=len(pending), disable=not progress, file=sys.stderr, unit="run", desc=spec.name)
    while todo:
        results = _execute(todo, out, workers, backend, ray_address)
        todo = []
        for run, result in results:
            attempts[run.run_id] += 1
            if result["status"] == "ok":
                bar.update(1)
                (out / "records" / f"{run.run_id}.failed.json").unlink(missing_ok=True)
                failed.pop(run.run_id, None)
            elif attempts[run.run_id] <= RETRIES:
                todo.append(run)
            else:
                failed[run.run_id] = result
                (out / "records" / f"{run.run_id}.failed.json").write_text(json.dumps(result, indent=2) + "\n")
                bar.update(1)
    bar.close()
    return {
        "runs": len(runs),
        "skipped": len(runs) - len(pending),
        "done": len(pending) - len(failed),
        "failed": sorted(failed),
    }


def _execute(runs: list[RunSpec], out: Path, workers: int, backend: str, ray_address: str | None):
    args = [(r.to_dict(), str(out)) for r in runs]
    if backend == "local":
        if workers == 1:
            return [(r, _guarded(*a)) for r, a in zip(runs, args, strict=True)]
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(_guarded, *a): r for r, a in zip(runs, args, strict=True)}
            return [(futures[f], f.result()) for f in as_completed(futures)]
    if backend == "ray":
        try:
            import ray
        except ImportError as exc:
            raise StudySpecError("--backend ray needs Ray: pip install 'sbdata[ray]'") from exc
        started = not ray.is_initialized()
        if started:
            ray.init(address=ray_address, num_cpus=None if ray_address else workers, include_dashboard=False)
        try:
            remote = ray.remote(num_cpus=1)(_guarded)
            refs = [remote.remote(*a) for a in args]
            return list(zip(runs, ray.get(refs), strict=True))
        finally:
            if started:
                ray.shutdown()
    raise StudySpecError(f"unknown backend {backend!r}: choose local or ray")
