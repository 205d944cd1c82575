"""Versioned Minari datasets of the SB1 scenarios: recipes, locks, generation, verification and download.

    import sbdata.datasets as sd
    ds = sd.load("sbdata/sb1-winter/schedule-v4", generate_missing=True)  # a minari.MinariDataset
    buffer = sd.to_d3rlpy("sbdata/sb1-winter/schedule-v4")                 # a d3rlpy ReplayBuffer, lossless
    buffer, env = sd.get_minari("sbdata/sb1-winter/schedule-v4")           # d3rlpy's get_minari, aligned

Ids are `sbdata/<scenario>/<policy>-v<N>`; recipes and locks live in the repository's `datasets/`,
the data under Minari's root ($MINARI_DATASETS_PATH, default ~/.minari/datasets). DATASETS.md is the
catalogue for people.
"""

from __future__ import annotations

from sbdata.datasets.d3rlpy_convert import to_d3rlpy_episodes, to_replay_buffer
from sbdata.datasets.generate import Episodes, dataset_dir, minari_root
from sbdata.datasets.recipes import DatasetError, Recipe, catalogue, get_recipe, parse_id
from sbdata.datasets.remote import download, pack
from sbdata.datasets.store import (
    delete,
    ensure_installed,
    generate,
    installed,
    installed_here,
    listing,
    read_episodes,
    verify,
)

DEFAULT_REMOTE_ENV = "SBDATA_REMOTE"


def load(dataset_id: str, generate_missing: bool = False, download_from: str | None = None):
    """The installed Minari dataset `dataset_id`.

    When it is not installed: `download_from` (a remote URL) downloads it, else `generate_missing`
    generates it from its recipe; otherwise `DatasetError` says how to get it.
    """
    import minari

    parse_id(dataset_id)
    if not (dataset_dir(dataset_id) / "data" / "metadata.json").exists():
        if download_from is not None:
            download(dataset_id, download_from)
        elif generate_missing:
            generate(get_recipe(dataset_id))
        else:
            raise DatasetError(
                f"dataset {dataset_id} is not installed under {minari_root()}: run "
                f"`sbdata datasets generate {dataset_id}` or `sbdata datasets download {dataset_id} --remote URL`"
            )
    return minari.load_dataset(dataset_id)


def to_d3rlpy(dataset_id: str):
    """The installed dataset as a d3rlpy `ReplayBuffer` (continuous, 2 actions), every transition kept
    (see `d3rlpy_convert`)."""
    return to_replay_buffer(read_episodes(dataset_id))


def get_minari(dataset_id: str, generate_missing: bool = False):
    """`(ReplayBuffer, env)` like `d3rlpy.datasets.get_minari`, but with every episode aligned and kept.

    d3rlpy's own `get_minari` loads these datasets too, but with Minari 0.5 (T + 1 observations per
    episode) it shifts episode k by k rows; use this instead. The env is the dataset's
    `recover_environment()`, wrapped in its time limit like d3rlpy's.
    """
    dataset = load(dataset_id, generate_missing=generate_missing)
    return to_d3rlpy(dataset_id), dataset.recover_environment()


__all__ = [
    "DatasetError",
    "Episodes",
    "Recipe",
    "catalogue",
    "dataset_dir",
    "delete",
    "download",
    "ensure_installed",
    "generate",
    "get_minari",
    "get_recipe",
    "installed",
    "installed_here",
    "listing",
    "load",
    "minari_root",
    "pack",
    "parse_id",
    "read_episodes",
    "to_d3rlpy",
    "to_d3rlpy_episodes",
    "to_replay_buffer",
    "verify",
]
