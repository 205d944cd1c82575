"""Dataset recipes: what a dataset id is made of, read from `datasets/<scenario>/<policy>-vN.toml`.

A recipe names the scenario, the policy (and its options), the number of episodes, the first episode
seed (episode i uses seed + i) and the environment keywords. Its id is `sbdata/<scenario>/<name>-v<N>`.
"""

from __future__ import annotations

import hashlib
import os
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from sbdata.policies import POLICIES
from sbdata.scenarios import HELD_OUT_MAX, HELD_OUT_SEED_BASE, SCENARIOS
from sbdata.shipped import shipped

ID_PATTERN = re.compile(r"^sbdata/(?P<scenario>[a-z0-9][a-z0-9-]*)/(?P<name>[a-z0-9][a-z0-9-]*)-v(?P<version>\d+)$")
SHIPPED_CATALOGUE = shipped("datasets")


def catalogue_dir() -> Path:
    """Where recipes and locks live: $SBDATA_CATALOGUE, else the shipped `datasets/` (`sbdata.shipped`)."""
    return Path(os.environ.get("SBDATA_CATALOGUE", SHIPPED_CATALOGUE))


RECIPE_KEYS = {
    "id",
    "scenario",
    "policy",
    "episodes",
    "seed",
    "description",
    "policy_options",
    "env",
    "supersedes",
}
POLICY_OPTION_KEYS = {"noise_sigma", "water_k", "air_k", "seed"}
ENV_KEYS = {
    "fidelity",
    "physics",
    "days",
    "calibrated",
    "reset",
    "zone_modes",
    "zone_model",
    "plan_scale",
    "observation",
    "reward_weights",
    "reward_max_electricity_w",
    "water_bounds_k",
    "air_bounds_k",
}


class DatasetError(ValueError):
    """A bad dataset id, recipe, lock or archive; the message names what is wrong."""


@dataclass(frozen=True)
class Recipe:
    """How to generate one dataset."""

    id: str
    scenario: str
    policy: str
    episodes: int
    seed: int
    description: str
    policy_options: dict = field(default_factory=dict)
    env: dict = field(default_factory=dict)
    path: Path | None = None
    supersedes: str | None = None  # the older id this one replaces (declared in the newer recipe)
    superseded_by: str | None = None  # the newer id that replaces this one (found in the catalogue)

    @property
    def version(self) -> int:
        return int(parse_id(self.id)["version"])

    @property
    def transitions(self) -> int:
        return self.episodes * 288 * int(self.env.get("days", 1))

    def env_kwargs(self) -> dict:
        """Keywords of `sbdata.env.EnvConfig` for this dataset."""
        return {"scenario": self.scenario, **self.env}

    def sha256(self) -> str:
        """Digest of the recipe's content (the TOML file's bytes when it has one)."""
        if self.path is not None:
            return hashlib.sha256(self.path.read_bytes()).hexdigest()
        return hashlib.sha256(repr(self).encode()).hexdigest()


def parse_id(dataset_id: str) -> dict:
    """{"scenario", "name", "version"} of an id; `DatasetError` if it is not `sbdata/<scenario>/<name>-v<N>`."""
    m = ID_PATTERN.match(dataset_id)
    if m is None:
        raise DatasetError(
            f"malformed dataset id {dataset_id!r}: ids look like sbdata/<scenario>/<policy>-v<N>, "
            "e.g. sbdata/sb1-summer/schedule-v3"
        )
    return m.groupdict()


def read_recipe(path: str | Path) -> Recipe:
    """Parse and check one recipe file."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise DatasetError(f"cannot read recipe {path}: {exc}") from exc
    where = f"recipe {path}"
    unknown = set(raw) - RECIPE_KEYS
    if unknown:
        raise DatasetError(f"{where}: unknown keys {sorted(unknown)}; allowed are {sorted(RECIPE_KEYS)}")
    missing = {"id", "scenario", "policy", "episodes", "seed", "description"} - set(raw)
    if missing:
        raise DatasetError(f"{where}: missing keys {sorted(missing)}")
    parts = parse_id(raw["id"])
    if parts["scenario"] != raw["scenario"]:
        raise DatasetError(f"{where}: id {raw['id']!r} names scenario {parts['scenario']!r}, not {raw['scenario']!r}")
    if raw["scenario"] not in SCENARIOS:
        raise DatasetError(f"{where}: unknown scenario {raw['scenario']!r}; known are {sorted(SCENARIOS)}")
    if raw["policy"] not in POLICIES:
        raise DatasetError(f"{where}: unknown policy {raw['policy']!r}; known are {sorted(POLICIES)}")
    for key in ("episodes", "seed"):
        v = raw[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if key == "episodes" else 0):
            raise DatasetError(f"{where}: {key} must be a whole number >= {1 if key == 'episodes' else 0}, got {v!r}")
    options = dict(raw.get("policy_options", {}))
    bad = set(options) - POLICY_OPTION_KEYS
    if bad:
        raise DatasetError(f"{where}: unknown policy_options {sorted(bad)}; allowed are {sorted(POLICY_OPTION_KEYS)}")
    env = dict(raw.get("env", {}))
    bad = set(env) - ENV_KEYS
    if bad:
        raise DatasetError(f"{where}: unknown env keys {sorted(bad)}; allowed are {sorted(ENV_KEYS)}")
    supersedes = raw.get("supersedes")
    if supersedes is not None:
        if not isinstance(supersedes, str):
            raise DatasetError(f"{where}: supersedes must be a dataset id, got {supersedes!r}")
        parse_id(supersedes)
    held_out = range(HELD_OUT_SEED_BASE, HELD_OUT_SEED_BASE + HELD_OUT_MAX)
    seeds = range(raw["seed"], raw["seed"] + raw["episodes"])
    if seeds.start < held_out.stop and held_out.start < seeds.stop:
        raise DatasetError(
            f"{where}: episode seeds {seeds.start}-{seeds.stop - 1} overlap the held-out evaluation seeds "
            f"{held_out.start}-{held_out.stop - 1} (`sbdata evaluate`); pick another seed"
        )
    return Recipe(
        id=raw["id"],
        scenario=raw["scenario"],
        policy=raw["policy"],
        episodes=raw["episodes"],
        seed=raw["seed"],
        description=str(raw["description"]),
        policy_options=options,
        env=env,
        path=path,
        supersedes=supersedes,
    )


def recipe_path(dataset_id: str) -> Path:
    parts = parse_id(dataset_id)
    return catalogue_dir() / parts["scenario"] / f"{parts['name']}-v{parts['version']}.toml"


def get_recipe(dataset_id: str) -> Recipe:
    """The catalogue's recipe for `dataset_id`; `DatasetError` naming the known versions otherwise."""
    path = recipe_path(dataset_id)
    if not path.exists():
        parts = parse_id(dataset_id)
        versions = sorted(p.stem for p in (catalogue_dir() / parts["scenario"]).glob(f"{parts['name']}-v*.toml"))
        hint = f"; the catalogue has {', '.join(versions)}" if versions else ""
        raise DatasetError(f"unknown dataset {dataset_id!r}: no recipe at {path}{hint}")
    recipe = read_recipe(path)
    if recipe.id != dataset_id:
        raise DatasetError(f"recipe {path} declares id {recipe.id!r}, expected {dataset_id!r}")
    newer = [
        r.id for r in _read_all(skip_broken=True) if r.supersedes == dataset_id
    ]  # another broken recipe is not this one's problem
    return replace(recipe, superseded_by=newer[0]) if newer else recipe


def _read_all(skip_broken: bool = False) -> list[Recipe]:
    out = []
    for path in catalogue_dir().glob("*/*.toml"):
        try:
            out.append(read_recipe(path))
        except DatasetError:
            if not skip_broken:
                raise
    return out


def catalogue() -> list[Recipe]:
    """Every recipe in the catalogue, sorted by id, each with the id that supersedes it (if any)."""
    recipes = _read_all()
    newer = {r.supersedes: r.id for r in recipes if r.supersedes}
    return sorted((replace(r, superseded_by=newer.get(r.id)) for r in recipes), key=lambda r: r.id)
