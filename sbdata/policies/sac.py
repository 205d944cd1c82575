"""The trained SAC behaviour policy: a d3rlpy checkpoint in `policies/` with a policy card.

A card (`policies/<name>/card.json`) records how the checkpoint was trained, what it scored and the
checkpoint's sha256. d3rlpy checkpoints are pickles, so `load_checkpoint` checks the file against its
card before it unpickles anything, and refuses a file that does not match.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sbdata.jsonfiles import write_json
from sbdata.policies.rules import Policy
from sbdata.shipped import shipped

POLICY_DIR = shipped("policies")
DEFAULT_SAC = "sac-sb1-summer-v1"


class PolicyError(ValueError):
    """A missing, corrupt or mismatched policy checkpoint."""


def policy_dir() -> Path:
    """Where policy artefacts live: $SBDATA_POLICIES, else the shipped `policies/` (`sbdata.shipped`)."""
    return Path(os.environ.get("SBDATA_POLICIES", POLICY_DIR))


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def policy_folder(name: str | Path) -> Path:
    """The folder of policy `name`: a folder holding a card.json itself, else `policy_dir() / name`."""
    path = Path(name)
    return path if (path / "card.json").is_file() else policy_dir() / name


def read_card(name: str | Path) -> tuple[dict, Path]:
    """A policy's card and its checkpoint path; `PolicyError` when the card is missing or malformed."""
    folder = policy_folder(name)
    card_path = folder / "card.json"
    if not card_path.exists():
        known = sorted(p.parent.name for p in policy_dir().glob("*/card.json")) if policy_dir().exists() else []
        raise PolicyError(f"no policy card at {card_path} (known policies: {', '.join(known) or 'none'})")
    try:
        card = json.loads(card_path.read_text())
        checkpoint = folder / card["checkpoint"]
        card["sha256"]  # noqa: B018
    except (ValueError, KeyError) as exc:
        raise PolicyError(f"policy card {card_path} is malformed: {exc}") from exc
    return card, checkpoint


def load_checkpoint(name: str | Path = DEFAULT_SAC, device: str = "cpu"):
    """The d3rlpy algorithm of policy `name` on torch `device` (a resolved one), after its file matched the
    sha256 on its card."""
    card, checkpoint = read_card(name)
    if not checkpoint.exists():
        raise PolicyError(f"policy {name}: checkpoint {checkpoint} is missing")
    digest = sha256_file(checkpoint)
    if digest != card["sha256"]:
        raise PolicyError(
            f"policy {name}: checkpoint {checkpoint} has sha256 {digest}, its card says {card['sha256']}; "
            "refusing to unpickle it"
        )
    from sbdata.d3rlpy_support import import_d3rlpy

    return import_d3rlpy().load_learnable(str(checkpoint), device=device)


def seeded_sampler(algo, seed: int) -> Callable[[np.ndarray], np.ndarray]:
    """obs (N, F) -> one sample of `algo`'s stochastic policy per row, from a torch generator seeded by `seed`
    that carries on from call to call (the global torch state is restored after each call)."""
    import torch

    state = torch.Generator().manual_seed(seed).get_state()

    def sample(obs: np.ndarray) -> np.ndarray:
        nonlocal state
        saved = torch.get_rng_state()
        torch.set_rng_state(state)
        try:
            out = np.asarray(algo.sample_action(np.asarray(obs, np.float32)), np.float64)
            state = torch.get_rng_state()
        finally:
            torch.set_rng_state(saved)
        return out

    return sample


def sac_policy(name: str = DEFAULT_SAC, stochastic: bool = False, seed: int = 0) -> Policy:
    """SAC's deterministic action (the tanh of its mean), or a sample from its policy (seeded)."""
    algo = load_checkpoint(name)
    if not stochastic:
        return lambda obs, t_utc: np.asarray(algo.predict(np.asarray(obs, np.float32)), np.float64)
    sample = seeded_sampler(algo, seed)
    return lambda obs, t_utc: sample(obs)


def publish(run_dir: str | Path, name: str) -> Path:
    """Copy a finished SAC run's final checkpoint to `policies/<name>/` with its card; returns the card path."""
    import shutil

    run_dir = Path(run_dir)
    summary_path, final = run_dir / "summary.json", run_dir / "final.d3"
    if not summary_path.exists() or not final.exists():
        raise PolicyError(f"{run_dir} is not a finished training run (no summary.json / final.d3)")
    summary = json.loads(summary_path.read_text())
    config = json.loads((run_dir / "config.json").read_text())
    metrics = [json.loads(x) for x in (run_dir / "metrics.jsonl").read_text().splitlines() if x.strip()]
    curve = [
        {
            "iteration": m["iteration"],
            "total_cost_usd": m["eval"]["total_cost_usd"],
            "return": m["eval"]["episode_return"],
        }
        for m in metrics
        if "eval" in m
    ]
    folder = policy_dir() / name
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(final, folder / "model.d3")
    card = {
        "name": name,
        "algorithm": "SAC (d3rlpy)",
        "checkpoint": "model.d3",
        "sha256": sha256_file(folder / "model.d3"),
        "config": config,
        "seed": config["seed"],
        "training_curve": curve,
        "evaluation": {"converged": summary["converged"], "best": summary["best"], "last": summary["last"]},
        "floor_usd": summary["floor_usd"],
        "schedule_usd": summary["schedule_usd"],
    }
    card_path = folder / "card.json"
    write_json(card_path, card)
    return card_path
