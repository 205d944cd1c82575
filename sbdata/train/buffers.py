"""Buffer and dataset mixes: `schedule:1440,min-action:2880` -> exact transition counts from named datasets.

A source is a dataset id (`sbdata/sb1-winter/schedule-v4`) or a short name resolved in the scenario's
catalogue (`schedule` -> the newest `sbdata/<scenario>/schedule-v<N>`). Counts are transitions; a
fraction mix (`schedule:0.5,random:0.5`) needs a total. Transitions are taken as whole episodes in an
order shuffled by the seed, the last one cut to the exact count (its final observation kept as the
next observation of its last transition).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from sbdata.datasets import DatasetError, catalogue, read_episodes
from sbdata.datasets.recipes import parse_id

STEP_S = 300.0
_ITEM = re.compile(r"^\s*(?P<name>[A-Za-z0-9_/.-]+)\s*:\s*(?P<amount>[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*$")


class BufferSpecError(ValueError):
    """A malformed mix, an unknown source, or more transitions than a source or the buffer holds."""


@dataclass(frozen=True)
class Source:
    dataset_id: str
    transitions: int


def resolve_source(name: str, scenario: str, env: dict | None = None) -> str:
    """A full dataset id for `name` (an id, or a short name in `scenario`'s catalogue): the newest version
    recorded in the env of the keywords `env` (the scenario's own settings when None), or the newest of
    all when none was (`check_sources` then names the difference)."""
    from sbdata.env import make_config

    if name.startswith("sbdata/"):
        parse_id(name)
        return name
    versions = [r for r in catalogue() if r.scenario == scenario and parse_id(r.id)["name"] == name]
    if not versions:
        known = sorted({parse_id(r.id)["name"] for r in catalogue() if r.scenario == scenario})
        raise BufferSpecError(f"no dataset {name!r} for scenario {scenario!r}: known are {', '.join(known) or 'none'}")
    versions.sort(key=lambda r: r.version, reverse=True)
    target = make_config(scenario=scenario, **(env or {}))
    return next((r.id for r in versions if not env_differences(r, target)), versions[0].id)


def env_differences(recipe, config) -> list[str]:
    """The scenario settings (and fidelity) in which `recipe`'s env differs from `config` (an `EnvConfig`)."""
    import dataclasses

    from sbdata.env import make_config

    recorded = make_config(**recipe.env_kwargs())
    a, b = recorded.resolve(), config.resolve()
    differ = [f.name for f in dataclasses.fields(a) if getattr(a, f.name) != getattr(b, f.name)]
    return differ + (["fidelity"] if recorded.fidelity != config.fidelity else [])


def parse_mix(spec: str, scenario: str, total: int | None = None, env: dict | None = None) -> list[Source]:
    """Sources of a mix spec: counts (`a:1440,b:2880`), or fractions of `total` (`a:0.5,b:0.5`), each the
    newest version recorded in the env of the keywords `env` (`resolve_source`).

    "" or "empty" is the empty mix.
    """
    if not isinstance(spec, str):
        raise BufferSpecError(f"a mix must be a string like 'schedule:1440' or 'empty', got {spec!r}")
    spec = spec.strip()
    if spec in ("", "empty", "none"):
        return []
    items = []
    for part in spec.split(","):
        m = _ITEM.match(part)
        if m is None:
            raise BufferSpecError(f"malformed mix item {part!r}: write name:count or name:fraction, e.g. schedule:1440")
        items.append((m["name"], m["amount"]))
    fractions = all("." in a or "e" in a.lower() for _, a in items)
    sources = []
    if fractions:
        if total is None:
            raise BufferSpecError(f"mix {spec!r} gives fractions: also give the total number of transitions")
        weights = np.array([float(a) for _, a in items])
        if (weights < 0).any() or not np.isclose(weights.sum(), 1.0):
            raise BufferSpecError(f"mix fractions must be >= 0 and sum to 1, got {weights.tolist()}")
        counts = np.floor(weights * total).astype(int)
        counts[np.argmax(weights)] += total - counts.sum()
    else:
        if any(not a.isdigit() for _, a in items):
            raise BufferSpecError(f"mix {spec!r} mixes counts and fractions; use one or the other")
        counts = [int(a) for _, a in items]
    for (name, _), count in zip(items, counts, strict=True):
        if count < 0:
            raise BufferSpecError(f"negative count for {name!r}")
        sources.append(Source(resolve_source(name, scenario, env), int(count)))
    ids = [s.dataset_id for s in sources]
    if len(set(ids)) != len(ids):
        raise BufferSpecError(f"mix {spec!r} names a dataset twice")
    return sources


DEFAULT_WEIGHTS = (0.2, 0.4, 0.4)  # RewardConfig's (productivity, energy cost, carbon)


def check_sources(sources: list[Source], config) -> None:
    """Each source's recipe holds the transitions asked of it and was recorded in `config`'s env (an
    `EnvConfig`): the same scenario settings and fidelity. Reward weights and observation sets may
    differ: `select` relabels and converts. `BufferSpecError` names the first mismatch."""
    from sbdata.datasets import get_recipe

    for src in sources:
        if src.transitions == 0:
            continue
        recipe = get_recipe(src.dataset_id)
        if src.transitions > recipe.transitions:
            raise BufferSpecError(
                f"buffer source {src.dataset_id} holds {recipe.transitions:,} transitions; "
                f"{src.transitions:,} were asked for"
            )
        differ = env_differences(recipe, config)
        if differ:
            raise BufferSpecError(
                f"buffer source {src.dataset_id} was recorded in another env than this run's "
                f"(they differ in {', '.join(differ)}): train in the dataset's env, or pick a dataset of this one"
            )


def relabel(c1: np.ndarray, c2: np.ndarray, c3: np.ndarray, occupants: np.ndarray, weights, unoccupied) -> np.ndarray:
    """sbsim's regret reward of recorded terms under other weights, as the env computes it (float64):
    (w_p C1 - w_e C2 - w_c C3) / (w_p + w_e + w_c), with `unoccupied` weights when nobody is in."""
    w = np.where((occupants > 0)[..., None], np.asarray(weights, np.float64), np.asarray(unoccupied, np.float64))
    return (w[..., 0] * c1 - w[..., 1] * c2 - w[..., 2] * c3) / (w[..., 0] + w[..., 1] + w[..., 2])


def load_pieces(sources: list[Source], scenario, env: dict, seed: int, progress: bool = False) -> list[Piece]:
    """A trainer's transitions of `sources` for its env keywords `env`: checked against the recipes' envs,
    generated where not installed, drawn with `seed`, in the env's observation set and reward weights."""
    from sbdata.datasets import ensure_installed
    from sbdata.env import make_config

    check_sources(sources, make_config(scenario=scenario, **env))
    ensure_installed([s.dataset_id for s in sources if s.transitions], progress=progress)
    return select(
        sources,
        seed,
        env.get("observation", "sbsim"),
        env.get("reward_weights"),
        env.get("reward_weights_unoccupied"),
    )


def check_capacity(sources: list[Source], capacity: int) -> None:
    total = sum(s.transitions for s in sources)
    if total > capacity:
        raise BufferSpecError(f"the mix asks for {total:,} transitions but the buffer holds {capacity:,}")


@dataclass(frozen=True)
class Piece:
    """n transitions of one episode: n + 1 observations, n actions and rewards."""

    dataset_id: str
    episode_seed: int
    observations: np.ndarray  # (n+1, F) float32
    actions: np.ndarray  # (n, 2) float32
    rewards: np.ndarray  # (n,) float64
    terminated: bool
    times_utc: np.ndarray  # (n+1,) UTC epoch seconds of each observation

    def with_observation(self, kind: str) -> Piece:
        """The same transitions with observations of set `kind` (datasets store sbsim's 53 features).

        The Fourier set differs only in its time features, which the observation times give exactly.
        """
        if kind == "sbsim":
            return self
        from sbdata.observations import fourier_from_sbsim

        obs = fourier_from_sbsim(self.observations, self.times_utc)
        return Piece(
            self.dataset_id, self.episode_seed, obs, self.actions, self.rewards, self.terminated, self.times_utc
        )

    @property
    def transitions(self) -> int:
        return len(self.actions)

    def to_d3rlpy(self):
        """A d3rlpy `Episode` keeping all n transitions (a dummy last action/reward row, see d3rlpy_convert)."""
        from sbdata.d3rlpy_support import import_d3rlpy

        import_d3rlpy()
        from d3rlpy.dataset import Episode

        obs = self.observations.astype(np.float32)
        act = self.actions.astype(np.float32)
        rew = self.rewards.astype(np.float32)[:, None]
        if self.terminated:
            return Episode(obs[:-1], act, rew, terminated=True)
        return Episode(obs, np.vstack([act, np.zeros_like(act[:1])]), np.vstack([rew, np.zeros_like(rew[:1])]), False)


def select(
    sources: list[Source],
    seed: int,
    observation: str = "sbsim",
    reward_weights=None,
    reward_weights_unoccupied=None,
) -> list[Piece]:
    """Exactly each source's count of transitions (see the module docstring), drawn with `seed`.

    With reward weights other than a source's (given like the env keywords: None for the defaults),
    its rewards are relabelled from the recorded C1, C2, C3 and occupants (`relabel`), bit for bit what
    the env would have given."""
    from sbdata.datasets import get_recipe

    rng = np.random.default_rng(seed)
    weights = tuple(float(w) for w in (reward_weights or DEFAULT_WEIGHTS))
    unoccupied = weights if reward_weights_unoccupied is None else tuple(float(w) for w in reward_weights_unoccupied)
    out: list[Piece] = []
    for src in sources:
        if src.transitions == 0:
            continue
        try:
            eps = read_episodes(src.dataset_id)
        except DatasetError as exc:
            raise BufferSpecError(f"buffer source {src.dataset_id}: {exc}") from exc
        steps = eps.actions.shape[1]
        available = eps.n_episodes * steps
        if src.transitions > available:
            raise BufferSpecError(
                f"buffer source {src.dataset_id} holds {available:,} transitions; {src.transitions:,} were asked for"
            )
        times = eps.infos["time_utc"]  # row 0 is the reset (0); row k the end of step k
        recorded = tuple(float(w) for w in get_recipe(src.dataset_id).env.get("reward_weights", DEFAULT_WEIGHTS))
        rewards = eps.rewards
        if (weights, unoccupied) != (recorded, recorded):
            i = eps.infos
            rewards = relabel(
                i["C1"][:, 1:], i["C2"][:, 1:], i["C3"][:, 1:], i["occupants"][:, 1:], weights, unoccupied
            )
        order = rng.permutation(eps.n_episodes)
        full, rest = divmod(src.transitions, steps)
        picks = [(int(i), steps) for i in order[:full]] + ([(int(order[full]), rest)] if rest else [])
        for i, n in picks:
            out.append(
                Piece(
                    dataset_id=src.dataset_id,
                    episode_seed=int(eps.seeds[i]),
                    observations=eps.observations[i, : n + 1],
                    actions=eps.actions[i, :n],
                    rewards=rewards[i, :n],
                    terminated=bool(eps.terminations[i, n - 1]),
                    times_utc=np.concatenate([[times[i, 1] - STEP_S], times[i, 1:]])[: n + 1],
                ).with_observation(observation)
            )
    return out
