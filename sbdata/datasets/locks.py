"""Lock manifests: content hashes of every array, file hashes, summary statistics and provenance.

An array's digest is sha256 over its shape and its values in a canonical form (C order, little-endian,
a fixed dtype per array), concatenated over episodes in id order, so it does not depend on how the
file stores them. `compare` names every array, file or count that differs from a lock.
"""

from __future__ import annotations

import hashlib
import json
import platform
from pathlib import Path

import numpy as np

import sbdata
from sbdata.datasets.generate import INFO_FIELDS, Episodes
from sbdata.datasets.recipes import DatasetError, Recipe, get_recipe
from sbdata.policies import SAC_POLICIES

CANONICAL = {
    "observations": "<f4",
    "actions": "<f4",
    "rewards": "<f8",
    "terminations": "|b1",
    "truncations": "|b1",
}
INFO_DTYPE = "<f8"


def _digest(array: np.ndarray, dtype: str) -> str:
    a = np.ascontiguousarray(array, dtype=np.dtype(dtype))
    h = hashlib.sha256(f"{dtype}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def array_digests(episodes: Episodes) -> dict[str, str]:
    """sha256 of every array (infos as `infos/<key>`) and of the episode seeds."""
    out = {name: _digest(getattr(episodes, name), dtype) for name, dtype in CANONICAL.items()}
    for key in INFO_FIELDS:
        out[f"infos/{key}"] = _digest(episodes.infos[key], INFO_DTYPE)
    out["seeds"] = _digest(episodes.seeds, "<i8")
    return out


def file_digests(directory: Path) -> dict[str, dict]:
    """sha256 and size of every file under a dataset directory, by relative path."""
    out = {}
    for path in sorted(p for p in directory.rglob("*") if p.is_file()):
        h = hashlib.sha256()
        with path.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        out[path.relative_to(directory).as_posix()] = {"sha256": h.hexdigest(), "bytes": path.stat().st_size}
    return out


def _summary(values: np.ndarray) -> dict:
    return {
        "mean": float(values.mean()),
        "std": float(values.std(ddof=1)) if len(values) > 1 else 0.0,
        "min": float(values.min()),
        "max": float(values.max()),
    }


def statistics(episodes: Episodes) -> dict:
    """Per-episode cost (USD: a day's, or a week's in a -week scenario; the key says daily for the locks already
    written), CO2 (kg), comfort violation (%) and return, summarised."""
    i = episodes.infos
    cost = (i["electricity_cost_usd"] + i["gas_cost_usd"]).sum(axis=1)
    occupied = i["occupied_zones"].sum(axis=1)
    violation = np.where(occupied > 0, 100.0 * i["comfort_violations"].sum(axis=1) / np.maximum(occupied, 1), 0.0)
    return {
        "episodes": int(episodes.n_episodes),
        "transitions": int(episodes.actions.shape[0] * episodes.actions.shape[1]),
        "daily_cost_usd": _summary(cost),
        "electricity_cost_usd": _summary(i["electricity_cost_usd"].sum(axis=1)),
        "gas_cost_usd": _summary(i["gas_cost_usd"].sum(axis=1)),
        "co2_kg": _summary(i["co2_kg"].sum(axis=1)),
        "comfort_violation_pct": _summary(violation),
        "return": _summary(episodes.rewards.sum(axis=1)),
        "diversity": diversity(episodes),
    }


def diversity(episodes: Episodes) -> dict:
    """How much the episodes differ: distinct start dates, distinct daily costs, and how many of the
    observation features take more than one value across episodes at the same step."""
    from sbdata.sim.inputs.clock import local_fields

    starts = episodes.infos["time_utc"][:, 1] - 300.0  # row 1 is the end of the first step
    dates = local_fields(starts, "US/Pacific")["ordinal"]
    i = episodes.infos
    cost = (i["electricity_cost_usd"] + i["gas_cost_usd"]).sum(axis=1)
    obs = episodes.observations
    varying = np.any(obs.max(axis=0) != obs.min(axis=0), axis=0)
    return {
        "distinct_days": int(len(np.unique(dates))),
        "distinct_daily_costs": int(len(np.unique(np.round(cost, 6)))),
        "varying_features": int(varying.sum()),
        "features": int(obs.shape[2]),
    }


def versions() -> dict:
    import gymnasium
    import h5py
    import minari

    return {
        "sbdata": sbdata.__version__,
        "minari": minari.__version__,
        "numpy": np.__version__,
        "gymnasium": gymnasium.__version__,
        "h5py": h5py.__version__,
        "python": platform.python_version(),
    }


def simulator_settings(recipe: Recipe) -> dict:
    """The scenario and env settings the dataset was made with, and the zone network's digest."""
    from dataclasses import asdict

    from sbdata.env import make_config
    from sbdata.scenarios import zone_params_path

    cfg = make_config(**recipe.env_kwargs())
    sc = cfg.resolve()
    params = zone_params_path(sc) if cfg.fidelity == "zone" else None
    policy = None
    if recipe.policy in SAC_POLICIES:
        from sbdata.policies.sac import DEFAULT_SAC, read_card

        policy = {"name": DEFAULT_SAC, "checkpoint_sha256": read_card(DEFAULT_SAC)[0]["sha256"]}
    return {
        "policy_checkpoint": policy,
        "env": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()},
        "scenario": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(sc).items()},
        "zone_params_sha256": hashlib.sha256(params.read_bytes()).hexdigest() if params else None,
    }


def torch_capability(recipe: Recipe) -> str | None:
    """This machine's torch CPU capability (AVX2, AVX512, ...) for a recipe whose policy acts through torch,
    else None. Its actions are the same bits only on machines of the same capability (torch's MKL and oneDNN
    kernels round differently per instruction set); the simulator's bits are the same on every x86-64."""
    if recipe.policy not in SAC_POLICIES:
        return None
    import torch

    return torch.backends.cpu.get_cpu_capability()


def make_lock(recipe: Recipe, episodes: Episodes, directory: Path, reference_scores: tuple[float, float]) -> dict:
    capability = torch_capability(recipe)
    return {
        **({"torch_cpu_capability": capability} if capability else {}),
        "reference_scores": {"ref_min_score": reference_scores[0], "ref_max_score": reference_scores[1]},
        "id": recipe.id,
        "recipe_sha256": recipe.sha256(),
        "arrays": array_digests(episodes),
        "files": file_digests(directory),
        "statistics": statistics(episodes),
        "versions": versions(),
        "simulator": simulator_settings(recipe),
    }


def lock_path(recipe: Recipe) -> Path:
    if recipe.path is None:
        raise DatasetError(f"recipe {recipe.id} has no file, so it has no lock next to it")
    return recipe.path.with_suffix(".lock.json")


def read_lock(recipe: Recipe) -> dict:
    path = lock_path(recipe)
    if not path.exists():
        raise DatasetError(
            f"dataset {recipe.id} has no lock manifest at {path}: run `sbdata datasets generate {recipe.id}`"
        )
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"lock manifest {path} is not valid JSON: {exc}") from exc


def write_lock(recipe: Recipe, lock: dict) -> Path:
    path = lock_path(recipe)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(lock, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)
    return path


def compare(lock: dict, arrays: dict[str, str], files: dict[str, dict] | None = None) -> list[str]:
    """What differs from the lock, one line each (empty when everything matches)."""
    problems = []
    for name in sorted(set(lock["arrays"]) | set(arrays)):
        want, got = lock["arrays"].get(name), arrays.get(name)
        if want != got:
            problems.append(
                f"array {name}: "
                + ("missing from the dataset" if got is None else "not in the lock" if want is None else "differs")
            )
    if files is not None:
        for name in sorted(set(lock["files"]) | set(files)):
            want, got = lock["files"].get(name), files.get(name)
            if want != got:
                problems.append(
                    f"file {name}: "
                    + ("missing" if got is None else "unexpected" if want is None else "sha256 or size differs")
                )
    return problems


def dataset_checksums(summary: dict) -> dict:
    """sha256 of main_data.hdf5 of every dataset a run drew from, from the catalogue's locks."""
    sources = summary.get("initial_buffer") or summary.get("dataset") or {}
    out = {}
    for dataset_id in sources:
        try:
            out[dataset_id] = read_lock(get_recipe(dataset_id))["files"]["data/main_data.hdf5"]["sha256"]
        except (ValueError, KeyError):
            out[dataset_id] = None
    return out
