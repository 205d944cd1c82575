"""Re-score a study's finished records against the references this sbdata measures now: `sbdata study rereference`.

A run fixes its references (the floor, the schedule and random actions on the evaluation day) when it starts, so
a floor searched after it (`sbdata floor-search`, shipped in `sbdata/data/floor`) leaves its gaps and scores
measured against the old stand-in (min-action where no floor was stored). The costs a run measured do not depend
on the references; its gaps and normalised scores are linear in them. So each record's summary (best, last and
converged evaluations) is scored again, exactly, against the references measured now, and the record keeps what
it was measured against before under "rereferenced". A run folder still in the results directory gets the same:
its reference.json, summary.json and every evaluation in metrics.jsonl. A record of another environment than this
sbdata's (its scenario settings or zone network changed) is refused, not re-scored.
"""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

import numpy as np

from sbdata.jsonfiles import read_json, read_jsonl, write_json, write_text_atomic
from sbdata.study.spec import RunSpec

EVALUATIONS = ("best", "last", "converged")  # the summary's scored evaluations


def _references_of(summary: dict) -> tuple[float, float, float | None]:
    return summary["floor_usd"], summary["schedule_usd"], summary.get("random_usd")


def _same(a: tuple, b: tuple) -> bool:
    return all((x is None and y is None) or (x is not None and y is not None and np.isclose(x, y, rtol=1e-9, atol=1e-9))
               for x, y in zip(a, b, strict=True))  # fmt: skip


def rescored_summary(summary: dict, reference: dict) -> dict:
    """`summary` with its references, and the gaps and scores of its best, last and converged evaluations, from
    `reference` (`sbdata.provenance.measure_references`); the costs are unchanged."""
    from sbdata.provenance import eval_record

    out = {
        **summary,
        "floor_usd": reference["floor"]["total_cost_usd"],
        "schedule_usd": reference["schedule"]["total_cost_usd"],
        "random_usd": reference["random"]["total_cost_usd"],
        "floor_policy": reference.get("floor_policy", "min-action"),
    }
    for key in EVALUATIONS:
        if summary.get(key):
            out[key] = eval_record(summary[key], reference)
    return out


def rereference(results: Path, dry_run: bool = False, progress: bool = True) -> list[dict]:
    """Re-score every record of `results/records` whose references differ from this sbdata's; one change row
    each (run id, old and new floor policy and cost). `dry_run`: measure and report, write nothing. Every
    record is checked before any is written."""
    from tqdm import tqdm

    from sbdata.provenance import environment_digest, measure_references
    from sbdata.study.runner import run_env

    paths = sorted(p for p in (results / "records").glob("*.json") if not p.name.endswith(".failed.json"))
    if not paths:
        raise ValueError(f"{results} holds no finished records (records/*.json)")
    fresh: dict[str, dict] = {}
    plans = []
    for path in tqdm(paths, desc="references", unit="record", disable=not progress):
        record = read_json(path, "run record")
        run = RunSpec(**{k: v for k, v in record["run"].items() if k != "run_id"})
        if run.run_id != record["run"]["run_id"]:
            raise ValueError(f"{path}: its run settings give the id {run.run_id}, not {record['run']['run_id']}")
        key, config = run_env(run)
        if key not in fresh:
            digest = environment_digest(config)
            fresh[key] = {"digest": digest, "reference": measure_references(config, config.resolve().evaluation_seed)}
        if record.get("environment") != fresh[key]["digest"]:
            raise ValueError(
                f"{path}: the run trained in environment {record.get('environment')}, this sbdata builds "
                f"{fresh[key]['digest']} for it (its scenario settings or zone network changed): its costs are not "
                "this environment's, so re-scoring them would mix two buildings"
            )
        reference = fresh[key]["reference"]
        summary = record["summary"]
        new = (reference["floor"]["total_cost_usd"], reference["schedule"]["total_cost_usd"],
               reference["random"]["total_cost_usd"])  # fmt: skip
        if _same(_references_of(summary), new):
            continue
        plans.append((path, record, reference))
    changes = [
        {"run_id": r["run"]["run_id"], "floor_policy_was": r["summary"].get("floor_policy", "min-action"),
         "floor_usd_was": r["summary"]["floor_usd"], "floor_policy": ref.get("floor_policy", "min-action"),
         "floor_usd": ref["floor"]["total_cost_usd"]}
        for _, r, ref in plans
    ]  # fmt: skip
    if dry_run:
        return changes
    today = dt.date.today().isoformat()
    for (path, record, reference), change in zip(plans, changes, strict=True):
        summary = rescored_summary(record["summary"], reference)
        was = {"on": today, "floor_policy": change["floor_policy_was"], "floor_usd": change["floor_usd_was"],
               "schedule_usd": record["summary"]["schedule_usd"],
               "random_usd": record["summary"].get("random_usd")}  # fmt: skip
        write_json(path, {**record, "summary": summary, "rereferenced": [*record.get("rereferenced", []), was]})
        _rescore_run_folder(results / "runs" / record["run"]["run_id"], reference)
    return changes


def _rescore_run_folder(folder: Path, reference: dict) -> None:
    """The run folder's reference.json, summary.json and metrics.jsonl evaluations against `reference`."""
    from sbdata.provenance import eval_record

    if not folder.is_dir():
        return
    write_json(folder / "reference.json", reference)
    if (folder / "summary.json").exists():
        write_json(folder / "summary.json", rescored_summary(read_json(folder / "summary.json", "summary"), reference))
    metrics = folder / "metrics.jsonl"
    if metrics.exists():
        rows = [{**m, "eval": eval_record(m["eval"], reference)} if "eval" in m else m
                for m in read_jsonl(metrics, "training metrics")]  # fmt: skip
        write_text_atomic(metrics, "".join(json.dumps(m) + "\n" for m in rows))
