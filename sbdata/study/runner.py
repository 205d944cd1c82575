"""`sbdata study run SPEC`: expand a spec into runs and execute them, resumably, locally or on Ray.

A results directory holds `study.json` (the spec's name and sha256), a copy of the spec, `runs/<id>/`
(each trainer's run directory) and `records/<id>.json` (one JSON record per finished run). Rerunning
skips finished runs and resumes unfinished ones from their checkpoints; a run that fails is retried
once, then reported in `records/<id>.failed.json`. A directory made by another spec is refused.
`methods` runs only the named methods' runs (the offline baselines on one machine, SAC on another), and
`scenarios` only the runs in those scenarios.
Each run is claimed while it trains (an exclusive lock on `runs/<id>.claim`), so several runners can
share one results directory: a run another runner holds is left to it and reported as busy. On the Ray
backend (`sbdata.study.ray_backend`) the tasks need no view of the directory: this process claims their runs
and writes what they send back.

The spec is checked completely (every run's trainer settings, env keywords and mix) before anything
is written. The progress bar moves as each run finishes. Ctrl-C stops at once: queued runs are
dropped, running ones are stopped (they keep their last checkpoint), finished records stay. SIGTERM
(`kill`, a batch scheduler's stop) and SIGINT sent to a study started in the background (which the
shell started with SIGINT ignored) stop it the same way. Workers ignore SIGINT (a Ctrl-C reaches the whole
process group): this process stops them.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import traceback
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from multiprocessing import get_context
from multiprocessing.connection import wait
from pathlib import Path

from tqdm import tqdm

from sbdata.device import check_bf16, check_device, resolve_device
from sbdata.jsonfiles import directory_problem, read_json, write_atomic, write_json
from sbdata.study.ray_backend import execute_ray
from sbdata.study.runs import claim, run_datasets, train_run
from sbdata.study.spec import RunSpec, StudySpec, StudySpecError, read_spec

RETRIES = 1


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during a study; the message says what finished and how to resume."""


def execute_run(run_dict: dict, out_dir: str, device: str = "cpu") -> dict:
    """Train one run (in a worker process, on torch `device`) in `<out_dir>/runs/<id>/` and write its record; returns
    the record, or a result with status "busy" when another runner holds the run's claim (or finished it meanwhile)."""
    out = Path(out_dir)
    with claim(out / "runs" / f"{run_dict['run_id']}.claim") as mine:
        if not mine or (out / "records" / f"{run_dict['run_id']}.json").exists():
            return {"run": run_dict, "status": "busy"}
        record = train_run(run_dict, out / "runs" / run_dict["run_id"], device=device)
        write_json(out / "records" / f"{run_dict['run_id']}.json", record)
        return record


def _guarded(run_dict: dict, out_dir: str, device: str = "cpu") -> dict:
    """`execute_run` with the trainer's one torch thread and failures returned, not raised."""
    from sbdata.train.common import set_threads

    set_threads(1)
    try:
        return execute_run(run_dict, out_dir, device)
    except Exception as exc:  # a worker reports every failure to the parent
        return {
            "run": run_dict,
            "status": "failed",
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
        }


def _worker(run_dict: dict, out_dir: str, conn, device: str = "cpu") -> None:
    """A worker process: one run, its result sent back on `conn`. It ignores SIGINT (blocked from its start on,
    `_start_worker`): a Ctrl-C is the parent's to act on, which stops its workers with SIGTERM.

    The parent's SIGTERM (`Process.terminate`) exits through Python too, so the process's finalizers run:
    killed outright, it left its semaphores to the resource tracker, which warned of them on every stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # discards a SIGINT that came while it was blocked
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    signal.signal(signal.SIGTERM, _exit_on_signal)
    try:
        conn.send(_guarded(run_dict, out_dir, device))
    finally:
        # The run is over: a stop from here on lets the process finish exiting. Raising SystemExit inside its
        # exit finalizers (torch's, at shutdown) printed "Exception ignored ... Traceback" on a Ctrl-C.
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        conn.close()


def _exit_on_signal(signum: int, frame) -> None:
    raise SystemExit(128 + signum)


def run_env(run: RunSpec):
    """A run's env (an `EnvConfig`) and its key: the scenario, with the env settings where it has any."""
    from sbdata.provenance import eval_config

    cfg = run.train_config()
    key = cfg.scenario if not cfg.env else f"{cfg.scenario} {json.dumps(cfg.env, sort_keys=True)}"
    return key, eval_config(cfg.scenario, cfg.env)


def environments(spec: StudySpec) -> dict[str, str]:
    """A digest of every scenario the runs train in, with their env settings: all the scenario's settings
    (the reward's included) and its zone network's bytes, keyed by `run_env`'s key."""
    from sbdata.provenance import environment_digest

    return {key: environment_digest(config) for key, config in dict(map(run_env, spec.runs())).items()}


def check_unrecorded_environments(spec: StudySpec, out: Path) -> None:
    """For a results directory of an sbdata that recorded no environments: every run's stored references
    must be what this sbdata measures for its environment, else the directory holds runs of another
    scenario, reward or zone network (`StudySpecError`)."""
    from sbdata.provenance import measure_references, same_references

    fresh = {}
    for run in spec.runs():
        path = out / "runs" / run.run_id / "reference.json"
        if not path.exists():
            continue
        key, config = run_env(run)
        if key not in fresh:
            fresh[key] = measure_references(config, config.resolve().evaluation_seed)
        stored = read_json(path, "reference days")
        if not same_references(stored, fresh[key]):
            raise StudySpecError(
                f"results directory {out} was made in another environment of {run.scenario} than this sbdata's "
                f"(run {run.run_id}: the floor returned {stored['floor']['episode_return']:.4f}, here "
                f"{fresh[key]['floor']['episode_return']:.4f}); its runs would mix with new ones: use a new directory"
            )


def stamp_records(spec: StudySpec, out: Path, envs: dict[str, str]) -> None:
    """Give the finished records of a checked older directory (`check_unrecorded_environments`) their
    environment, so that they merge with the records its resumed runs will write."""
    for run in spec.runs():
        path = out / "records" / f"{run.run_id}.json"
        if not path.exists():
            continue
        record = read_json(path, "run record")
        if "environment" not in record:
            write_json(path, {**record, "environment": envs[run_env(run)[0]]})


def prepare(
    spec_path: str | Path, out_dir: str | Path, progress: bool = False, amend: bool = False
) -> tuple[StudySpec, Path]:
    """Check the spec and the results directory (refusing one made by another spec, or on scenarios that
    have changed since: their records would mix with new ones), then set it up.

    `amend`: take a directory made by an earlier version of the spec when every record in it is still a run
    of this one (a run's id hashes all its settings, so the record is this spec's run to the bit): methods,
    seeds or mixes added, or a method narrowed to the runs it has finished. The marker then holds this
    spec's hash (and the earlier ones in `amended_from`), and `spec.toml` this spec.
    """
    spec = read_spec(spec_path)
    out = Path(out_dir)
    if problem := directory_problem(out):
        raise StudySpecError(f"results directory {out}: {problem}")
    marker = out / "study.json"
    envs = environments(spec)
    old = read_json(marker, "study marker") if marker.exists() else None
    amended = False
    if old is not None:
        if old.get("spec_sha256") != spec.sha256:
            ids = {r.run_id for r in spec.runs()}
            finished = [p.stem for p in (out / "records").glob("*.json") if not p.name.endswith(".failed.json")]
            outside = sorted(run_id for run_id in finished if run_id not in ids)
            why = ""
            if outside:
                more = " …" if len(outside) > 3 else ""
                why = f"; its records {', '.join(outside[:3])}{more} are no runs of this spec"
            elif not amend and old.get("name") == spec.name:
                why = "; every record in it is a run of this spec too: --amend extends the directory to this spec"
            if outside or not amend or old.get("name") != spec.name:
                raise StudySpecError(
                    f"results directory {out} holds study {old.get('name')!r} from another spec "
                    f"(sha256 {str(old.get('spec_sha256', '?'))[:12]}…){why}; use a new directory"
                )
            amended = True
        if "environments" not in old:
            check_unrecorded_environments(spec, out)
            stamp_records(spec, out, envs)
        changed = sorted(k for k, v in old.get("environments", envs).items() if envs.get(k) != v)
        if changed:
            raise StudySpecError(
                f"results directory {out} was made on other settings or zone networks of {', '.join(changed)} "
                "than this sbdata's: its runs would mix with new ones; use a new directory"
            )
    ensure_datasets(spec, progress=progress)
    warm_up(spec, progress=progress)
    if old is None or amended:
        (out / "records").mkdir(parents=True, exist_ok=True)
        spec_bytes = Path(spec_path).read_bytes()
        write_atomic(out / "spec.toml", lambda f: f.write(spec_bytes))
    if old is None or amended or "environments" not in old:  # an older directory, checked above, gains them
        history = [*old.get("amended_from", []), old["spec_sha256"]] if amended else []
        write_json(
            marker,
            {"name": spec.name, "spec_sha256": spec.sha256, "environments": envs}
            | ({"amended_from": history} if history else {}),
            sort_keys=False,
        )
    (out / "records").mkdir(parents=True, exist_ok=True)
    return spec, out


def ensure_datasets(spec: StudySpec, progress: bool = False) -> list[str]:
    """Generate (from their recipes) the datasets the runs draw from that are not installed yet."""
    from sbdata.datasets import ensure_installed

    return ensure_installed(sorted(set().union(*map(run_datasets, spec.runs()))), progress=progress)


def warm_up(spec: StudySpec, progress: bool = False) -> None:
    """Step each scenario's env once here, so the kernels compile (or load from the cache) once, not in
    every worker at the same time."""
    from sbdata.env import SB1VectorEnv
    from sbdata.sim.jit import kernel_cache_dir

    folder = kernel_cache_dir()
    if progress and (folder is None or not any(folder.rglob("*.nbi"))):
        print("compiling the simulator's kernels (first use on this machine, about 30 s)...", file=sys.stderr)
    for scenario in sorted({r.scenario for r in spec.runs()}):
        env = SB1VectorEnv(num_envs=1, scenario=scenario, **spec.env)
        env.reset(seed=0)
        env.step(env.action_space.sample() * 0.0)


class _Stops:
    """The study's handler of SIGINT and SIGTERM: the first raises KeyboardInterrupt, later ones are ignored
    (the study is already stopping: one raised into that would cut short stopping the workers). While
    `held` (a worker starting, which a stop then would leave half started and unknown to the parent) the first
    one waits, and is raised when the hold ends."""

    def __init__(self) -> None:
        self.holding, self.pending, self.stopping = 0, False, False

    def __call__(self, signum, frame) -> None:
        if self.stopping:
            return
        if self.holding:
            self.pending = True
            return
        self.stopping = True
        raise KeyboardInterrupt

    @contextmanager
    def held(self) -> Iterator[None]:
        self.holding += 1
        try:
            yield
        finally:
            self.holding -= 1
        if self.pending and not self.holding:
            self.pending = False
            self(None, None)


_STOPS: list[_Stops] = []  # the running study's handler, while `_stop_signals` has it installed


@contextmanager
def _stop_signals() -> Iterator[None]:
    """SIGTERM and SIGINT raise KeyboardInterrupt here while the study runs, once (`_Stops`; in the main thread
    only; on the Ray backend, Ray installs its own SIGTERM handler when it starts)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    stops = _Stops()
    previous = {s: signal.signal(s, stops) for s in (signal.SIGINT, signal.SIGTERM)}
    _STOPS.append(stops)
    try:
        yield
    finally:
        _STOPS.remove(stops)
        for s, handler in previous.items():
            if handler is not None:  # None: a handler set outside Python, which cannot be put back
                signal.signal(s, handler)


def run_study(
    spec_path: str | Path,
    out_dir: str | Path,
    workers: int = 2,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    methods: list[str] | None = None,
    amend: bool = False,
    scenarios: list[str] | None = None,
    device: str | None = None,
) -> dict:
    """Run every unfinished run of the spec (of `methods` and in `scenarios` only, when given) on torch `device` (else
    the spec's); returns counts of done and skipped runs, the runs another runner holds (`busy`) or has finished since
    (`finished_elsewhere`), and the failed ones with their reasons. `amend`: see `prepare`."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise StudySpecError(f"workers must be a whole number >= 1, got {workers!r}")
    if backend not in ("local", "ray"):
        raise StudySpecError(f"unknown backend {backend!r}: choose local or ray")
    spec = read_spec(spec_path)
    names = [m["name"] for m in spec.methods]
    unknown = sorted(set(methods or ()) - set(names))
    if unknown or methods == []:
        raise StudySpecError(f"{spec_path}: no method {unknown or methods!r} in this spec; its methods are {names}")
    unknown = sorted(set(scenarios or ()) - set(spec.scenarios))
    if unknown or scenarios == []:
        raise StudySpecError(
            f"{spec_path}: no scenario {unknown or scenarios!r} in this spec; its scenarios are {spec.scenarios}"
        )
    device = spec.device if device is None else check_device(device)
    if backend == "local":  # the workers' machine is this one: a GPU (or bf16 units) it lacks is an error now
        resolved = resolve_device(device)
        if any(r.budget.get("bf16") for r in spec.runs()):
            check_bf16(resolved)
    spec, out = prepare(spec_path, out_dir, progress=progress, amend=amend)
    runs = [
        r for r in spec.runs()
        if (methods is None or r.method in methods) and (scenarios is None or r.scenario in scenarios)
    ]  # fmt: skip
    pending = [r for r in runs if not (out / "records" / f"{r.run_id}.json").exists()]
    failed: dict[str, dict] = {}
    busy: list[str] = []
    attempts = {r.run_id: 0 for r in pending}
    bar = tqdm(
        total=len(runs), initial=len(runs) - len(pending), disable=not progress, file=sys.stderr, unit="run",
        desc=spec.name,
    )  # fmt: skip
    todo = list(pending)
    with _stop_signals():  # outside the handlers below: a second stop signal is ignored, not raised into them
        try:
            while todo:
                retry = []
                for run, result in _execute(todo, out, workers, backend, ray_address, bar, device):
                    attempts[run.run_id] += 1
                    if result["status"] == "busy":  # another runner trains it (or just finished it)
                        busy.append(run.run_id)
                    elif result["status"] == "ok":
                        (out / "records" / f"{run.run_id}.failed.json").unlink(missing_ok=True)
                        failed.pop(run.run_id, None)
                        bar.update(1)
                    elif attempts[run.run_id] <= RETRIES:
                        retry.append(run)
                    else:
                        failed[run.run_id] = result
                        write_json(out / "records" / f"{run.run_id}.failed.json", result)
                        bar.update(1)
                todo = retry
        except KeyboardInterrupt:
            done = sum((out / "records" / f"{r.run_id}.json").exists() for r in runs)
            raise StudyInterrupted(
                f"stopped with {done} of {len(runs)} runs finished (their records are in {out / 'records'}); rerun "
                "the same command to resume: finished runs are skipped, stopped ones resume from their checkpoints"
            ) from None
        finally:
            bar.close()
    elsewhere = sorted(run_id for run_id in busy if (out / "records" / f"{run_id}.json").exists())
    return {
        "runs": len(runs),
        "skipped": len(runs) - len(pending),
        "done": len(pending) - len(failed) - len(busy),
        "busy": sorted(set(busy) - set(elsewhere)),  # still held by another runner, without a record
        "finished_elsewhere": elsewhere,  # held by another runner when this one came to it, finished since
        "failed": {run_id: failed[run_id]["error"] for run_id in sorted(failed)},
    }


POLL_S = 2.0  # how often the parent looks at its workers (and their runs' progress)


def _execute(
    runs: list[RunSpec], out: Path, workers: int, backend: str, ray_address: str | None, bar=None, device: str = "cpu"
):
    """(run, result) pairs, yielded as each run finishes."""
    if backend == "ray":
        yield from execute_ray(runs, out, workers, ray_address, device)
        return
    yield from _execute_local(runs, out, workers, bar, device)


def _execute_local(runs: list[RunSpec], out: Path, workers: int, bar=None, device: str = "cpu"):
    """Each run in its own spawned process, `workers` at a time. A process that dies without a result (killed,
    out of memory) is a failed run; Ctrl-C (or any error here) terminates every running worker at once."""
    ctx = get_context("spawn")
    queue, running = list(runs), {}
    try:
        while queue or running:
            while queue and len(running) < workers:
                run = queue.pop(0)
                parent, child = ctx.Pipe(duplex=False)
                process = ctx.Process(target=_worker, args=(run.to_dict(), str(out), child, device), daemon=True)
                with _STOPS[-1].held() if _STOPS else nullcontext():
                    _start_worker(process)
                    child.close()
                    running[run.run_id] = (run, process, parent)
            wait([p.sentinel for _, p, _ in running.values()] + [c for _, _, c in running.values()], timeout=POLL_S)
            if bar is not None:
                bar.set_postfix_str(_progress(out, [r for r, _, _ in running.values()]), refresh=True)
            for run_id, (run, process, conn) in list(running.items()):
                result = None
                if conn.poll():
                    try:
                        result = conn.recv()
                    except EOFError:
                        result = None
                if result is None and process.is_alive():
                    continue
                process.join()
                if result is None:
                    result = {
                        "run": run.to_dict(),
                        "status": "failed",
                        "error": f"the worker process died (exit code {process.exitcode}) before the run finished",
                    }
                del running[run_id]
                yield run, result
    except BaseException:
        for _, process, _ in running.values():
            process.terminate()
        for _, process, _ in running.values():
            process.join(10)
            if process.is_alive():
                process.kill()
        raise


def _start_worker(process) -> None:
    """Start a worker with SIGINT blocked, as it inherits that through spawn's exec and keeps it until `_worker`
    ignores SIGINT: a Ctrl-C to the process group (a terminal's, `timeout -s INT`) during its imports raised
    KeyboardInterrupt in multiprocessing's bootstrap, with a traceback. (Blocked in the parent meanwhile, a SIGINT
    waits for the unblock; CPython's resource tracker starts the same way.)"""
    if not hasattr(signal, "pthread_sigmask"):  # Windows: no signal masks
        process.start()
        return
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()  # first: starting it unblocks SIGINT, whatever was blocked before
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        process.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def _progress(out: Path, running: list[RunSpec]) -> str:
    """'<run>: it 45/600' for each running run, from its metrics.jsonl."""
    parts = []
    for run in running:
        path = out / "runs" / run.run_id / "metrics.jsonl"
        try:
            done = max(0, sum(1 for line in path.open() if line.strip()) - 1)
        except OSError:
            done = 0
        total = run.budget["iterations"] if run.algorithm == "sac" else run.budget["offline_updates"]
        unit = "it" if run.algorithm == "sac" else "evals"
        if run.algorithm != "sac":
            total //= run.budget["offline_eval_every"]
        parts.append(f"{run.method} {run.scenario} s{run.seed}: {unit} {done}/{total}")
    return "; ".join(parts)
