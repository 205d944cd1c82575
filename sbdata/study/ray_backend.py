"""`sbdata study run --backend ray`: each run in a Ray task that never sees `--out`.

The driver claims a run (`runs/<id>.claim` under `--out`) when a CPU of the cluster is free for it, and sends
the task the run's current files (a stopped run's checkpoint and metrics, `transfer.pack`). The task trains
in a scratch folder of its own on whatever node Ray picks (removed when it ends), generating the datasets the
run draws from where that node lacks them. It is a generator: after each checkpoint it writes mid-run it yields
the checkpoint with the metrics and config (`transfer.resume_files`), and last the run's record with its kept
files (config, reference days, metrics, summary, the final policy). The driver writes each under
`<out>/runs/<id>/` and the record in `<out>/records/`, so a study stopped any time resumes from what
`--out` holds, under a new driver or on another cluster; a finished run keeps no checkpoint there.

A task asks Ray for one CPU, and for one GPU too when the study's device names one (cuda, cuda:N, or auto on a
cluster with GPUs: `sbdata.device.ray_gpus`); it trains on the GPU Ray gives it, which it sees as cuda:0.
"""

from __future__ import annotations

import queue
import shutil
import tempfile
import threading
import traceback
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import sbdata
from sbdata.device import DeviceError, ray_gpus
from sbdata.jsonfiles import write_json
from sbdata.study.runs import claim, run_datasets, train_run
from sbdata.study.spec import RunSpec, StudySpecError
from sbdata.study.transfer import pack, remove_checkpoints, resume_files, unpack, write_files

WAIT_S = 2.0  # the longest the driver waits on its tasks before it looks for free CPUs again


def execute_ray(
    runs: list[RunSpec], out: Path, workers: int, ray_address: str | None, device: str = "cpu"
) -> Iterator[tuple]:
    """(run, result) pairs as each run finishes (its files and record already written under `out`), or is found
    claimed by another runner or finished by one ("busy"). As many runs are claimed and sent as the cluster has
    CPUs (one each; on a GPU `device`, no more than it has GPUs), the rest when those finish. Without
    `ray_address`, a local Ray of `workers` CPUs is started and stopped again. Ctrl-C (or any error here) cancels
    every running task at once."""
    try:
        import ray
    except ImportError as exc:
        raise StudySpecError("--backend ray needs Ray: pip install 'sbdata[ray]'") from exc
    started = not ray.is_initialized()
    todo, running = list(runs), {}
    try:
        if started:  # in here: a Ctrl-C while Ray starts shuts down what it started
            local = {} if ray_address else {"num_cpus": workers, "_node_ip_address": "127.0.0.1"}  # one on loopback
            ray.init(address=ray_address, include_dashboard=False, **local)
        gpus, task_device = ray_gpus(device, ray.cluster_resources().get("GPU", 0))
        # a failed run is retried by the runner, resumed
        task = ray.remote(num_cpus=1, num_gpus=gpus, max_retries=0)(train_remote)
        while todo or running:
            while todo and len(running) < _slots(ray.cluster_resources(), gpus, device):
                run, held = todo.pop(0), ExitStack()
                try:
                    mine = held.enter_context(claim(out / "runs" / f"{run.run_id}.claim")) and not _finished(out, run)
                    if mine:
                        running[task.remote(run.to_dict(), pack(out / "runs" / run.run_id), task_device)] = (run, held)
                except BaseException:
                    held.close()
                    raise
                if not mine:
                    held.close()
                    yield run, {"run": run.to_dict(), "status": "busy"}
            ready, _ = ray.wait(list(running), num_returns=1, timeout=WAIT_S) if running else ([], [])
            for stream in ready:
                run, held = running[stream]
                result = _receive(ray, stream, run, out)
                if result is not None:
                    del running[stream]
                    held.close()
                    yield run, result
    except BaseException:
        for stream in running:
            ray.cancel(stream, force=True)
        raise
    finally:
        for _, held in running.values():
            held.close()
        if started:
            ray.shutdown()


def _slots(resources: dict, gpus: int, device: str) -> int:
    """How many runs the cluster trains at once: one a CPU, and with GPU tasks no more than its GPUs."""
    slots = max(1, int(resources.get("CPU", 1)))
    if not gpus:
        return slots
    if int(resources.get("GPU", 0)) < 1:
        raise DeviceError(f"device {device!r}: the Ray cluster has no GPU; use cpu or auto")
    return min(slots, int(resources["GPU"]))


def _finished(out: Path, run: RunSpec) -> bool:
    return (out / "records" / f"{run.run_id}.json").exists()


def _receive(ray, stream, run: RunSpec, out: Path) -> dict | None:
    """Write what a task sent next under `out`; its result when the run is over, else None."""
    try:
        item = ray.get(next(stream))
    except StopIteration:
        return _failed(run, "its Ray task ended without a result")
    except ray.exceptions.RayError as exc:  # the worker died, its node was lost, or sbdata failed outside the run
        return _failed(run, f"its Ray task failed: {type(exc).__name__}: {str(exc).strip().splitlines()[-1]}")
    run_dir = out / "runs" / run.run_id
    if "checkpoint" in item:
        write_files(run_dir, item["checkpoint"])
        return None
    result = item["result"]
    if result["status"] == "ok" and result["sbdata_version"] != sbdata.__version__:
        return _failed(
            run,
            f"its Ray task ran sbdata {result['sbdata_version']}, the driver {sbdata.__version__}: "
            "install the driver's sbdata on every node",
        )
    if result["status"] == "ok":
        write_files(run_dir, item["files"])
        remove_checkpoints(run_dir)
        write_json(out / "records" / f"{run.run_id}.json", result)
    return result


def _failed(run: RunSpec, why: str) -> dict:
    return {"run": run.to_dict(), "status": "failed", "error": f"the run did not finish: {why}"}


def train_remote(run_dict: dict, files: dict[str, bytes], device: str = "cpu") -> Iterator[dict]:
    """The Ray task: train the run on torch `device` in a scratch folder holding `files`; yields {"checkpoint":
    files} after each checkpoint written before the run's last iteration, then {"result": record, "files": files}
    (or a failed result, with its traceback). The run trains in a thread, which hands its checkpoints to this
    generator."""
    from sbdata.train.common import set_threads

    set_threads(1)
    scratch = Path(tempfile.mkdtemp(prefix="sbdata-run-"))
    try:
        run_dir = scratch / run_dict["run_id"]
        unpack(files, run_dir)
        events: queue.Queue = queue.Queue()
        trainer = threading.Thread(target=_train, args=(run_dict, run_dir, events, device), daemon=True)
        trainer.start()
        while "checkpoint" in (item := events.get()):
            yield item
        trainer.join()
        yield item
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _train(run_dict: dict, run_dir: Path, events: queue.Queue, device: str = "cpu") -> None:
    last = run_dict["budget"].get("iterations")

    def checkpointed(iteration: int) -> None:
        if iteration != last:  # the last one comes with the run's result, which needs no checkpoint
            events.put({"checkpoint": resume_files(run_dir)})

    result = {"result": {"run": run_dict, "status": "failed", "error": "the run's thread stopped without a result"}}
    try:
        ensure_node_datasets(RunSpec(**{k: v for k, v in run_dict.items() if k != "run_id"}))
        record = train_run(run_dict, run_dir, on_checkpoint=checkpointed, device=device)
        result = {"result": record, "files": pack(run_dir, checkpoints=False)}
    except Exception as exc:  # reported to the driver, which retries the run once
        result = {
            "result": {
                "run": run_dict,
                "status": "failed",
                "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(),
            }
        }
    finally:
        events.put(result)


def ensure_node_datasets(run: RunSpec) -> list[str]:
    """Generate the datasets `run` draws from that this node lacks (from their recipes, checked against their
    locks), one task of the node at a time: the others wait, then find them installed. Returns the ids made."""
    from sbdata.datasets import ensure_installed
    from sbdata.datasets.generate import minari_root

    needed = sorted(run_datasets(run))
    if not needed:
        return []
    try:
        import fcntl
    except ImportError:  # Windows: no lock
        return ensure_installed(needed)
    root = minari_root()
    root.mkdir(parents=True, exist_ok=True)
    with (root / ".sbdata-generate.lock").open("a") as lock:  # hidden: Minari lists no hidden entries
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            return ensure_installed(needed)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
