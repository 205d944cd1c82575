"""Study specs (TOML in `eval/`): scenarios, methods with grids, seeds and budgets, expanded into runs.

    name = "smoke"
    scenarios = ["sb1-summer"]
    seeds = [0, 1, 2]
    device = "cpu"           # cpu (the default), cuda, cuda:N or auto: where the runs train (not in their ids)
    [env]                    # env keywords for every run (e.g. plan_scale for a tiny building)
    [budget]
    iterations = 200         # online SAC iterations
    updates_per_iteration = 200
    eval_every = 5
    offline_updates = 10000
    offline_eval_every = 1000
    [[methods]]
    name = "sac-prefilled"
    algorithm = "sac"
    buffer = ["schedule:1440"]          # a list is a grid axis
    env_discount = ["coupled", "ignore"]
    [[methods]]
    name = "sac-long"        # a method may narrow the scenarios and override budget keys
    algorithm = "sac"
    buffer = "empty"
    scenarios = ["sb1-summer"]
    budget = { iterations = 400 }
    [[methods]]
    name = "cql"
    algorithm = "cql"
    dataset = ["schedule:0.5,random:0.5"]
    total = 50000

Axes of a method (each a value or a list): sac: buffer, env_discount, gamma, observation,
reward_weights, reward_weights_unoccupied, water_bounds_k, air_bounds_k, fixed_temperature, keep_demonstrations;
offline: dataset, total, env_discount, gamma, observation, reward_weights, reward_weights_unoccupied, water_bounds_k,
air_bounds_k. The bounds (K, [low, high], within the devices' limits `sbdata.sim.simulator.*_SETPOINT_LIMITS_K`)
are env keywords: they reach the run's `EnvConfig` and its id.
Every method may also take scenarios and seeds (subsets of the study's) and budget (overrides, e.g.
`stop_when_converged = true`; `bf16 = true`: the updates under bfloat16 autocast; `compile = true`: the
updates compiled). A key a method cannot take, or an unknown key anywhere, is an error that names it.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from sbdata.device import DeviceError, check_device
from sbdata.methods import ALGORITHMS
from sbdata.scenarios import SCENARIOS

TOP_KEYS = {"name", "description", "scenarios", "seeds", "device", "env", "budget", "methods"}
BUDGET_KEYS = {
    "stop_when_converged",
    "bf16",
    "compile",
    "iterations",
    "updates_per_iteration",
    "eval_every",
    "offline_updates",
    "offline_eval_every",
    "batch_size",
}
ENV_AXES = {"observation", "reward_weights", "reward_weights_unoccupied", "water_bounds_k", "air_bounds_k"}
SAC_AXES = {"buffer", "env_discount", "gamma", "fixed_temperature", "keep_demonstrations"} | ENV_AXES
OFFLINE_AXES = {"dataset", "total", "env_discount", "gamma"} | ENV_AXES
DEFAULT_BUDGET = {
    "iterations": 200,
    "updates_per_iteration": 200,
    "eval_every": 5,
    "offline_updates": 10_000,
    "offline_eval_every": 1_000,
    "batch_size": 256,
}
OPTIONAL_BUDGET = {"stop_when_converged": False, "bf16": False, "compile": False}  # left out of a run's id at default


class StudySpecError(ValueError):
    """A study spec with an unknown key or an impossible combination; the message names it."""


@dataclass(frozen=True)
class RunSpec:
    """One training run of a study."""

    method: str
    algorithm: str
    scenario: str
    seed: int
    params: dict = field(default_factory=dict)  # the method's axes for this run
    env: dict = field(default_factory=dict)
    budget: dict = field(default_factory=dict)

    @property
    def run_id(self) -> str:
        text = json.dumps(
            [self.method, self.algorithm, self.scenario, self.seed, self.params, self.env, self.budget], sort_keys=True
        )
        return f"{self.method}-{self.scenario}-s{self.seed}-{hashlib.sha256(text.encode()).hexdigest()[:10]}"

    def env_settings(self) -> tuple[dict, dict]:
        """This run's env keywords (the spec's `env` with the method's env axes) and its other params."""
        env = dict(self.env)
        params = dict(self.params)
        for key in ENV_AXES:
            if key in params:
                env[key] = params.pop(key)
        return env, params

    def train_config(self):
        """The trainer config of this run (`SACTrainConfig` or `OfflineTrainConfig`)."""
        from sbdata.train.offline import OfflineTrainConfig
        from sbdata.train.online import SACTrainConfig

        env, params = self.env_settings()
        b = self.budget
        if self.algorithm == "sac":
            return SACTrainConfig(
                scenario=self.scenario,
                env=env,
                seed=self.seed,
                iterations=b["iterations"],
                updates_per_iteration=b["updates_per_iteration"],
                eval_every=b["eval_every"],
                batch_size=b["batch_size"],
                checkpoint_every=max(1, min(10, b["iterations"])),
                stop_when_converged=b.get("stop_when_converged", False),
                bf16=b.get("bf16", False),
                compile=b.get("compile", False),
                **params,
            )
        total = params.pop("total", 50_000)
        return OfflineTrainConfig(
            algorithm=self.algorithm,
            scenario=self.scenario,
            env=env,
            seed=self.seed,
            updates=b["offline_updates"],
            eval_every=b["offline_eval_every"],
            batch_size=b["batch_size"],
            total_transitions=total,
            stop_when_converged=b.get("stop_when_converged", False),
            bf16=b.get("bf16", False),
            compile=b.get("compile", False),
            **params,
        )

    def check(self) -> None:
        """Everything a worker would reject, found now: trainer settings, env keywords, the mix, the datasets'
        sizes and their envs."""
        from sbdata.provenance import eval_config
        from sbdata.train.buffers import check_capacity, check_sources, parse_mix
        from sbdata.train.common import TrainingError

        cfg = self.train_config()
        env = eval_config(cfg.scenario, cfg.env)
        env.resolve()
        if self.algorithm == "sac":
            sources = parse_mix(cfg.buffer, cfg.scenario, env=cfg.env)
            check_capacity(sources, cfg.buffer_capacity)
        else:
            sources = parse_mix(cfg.dataset, cfg.scenario, cfg.total_transitions, env=cfg.env)
            if sum(s.transitions for s in sources) == 0:
                raise TrainingError("offline training needs a non-empty dataset mix")
        check_sources(sources, env)

    def to_dict(self) -> dict:
        return {
            "run_id": self.run_id,
            "method": self.method,
            "algorithm": self.algorithm,
            "scenario": self.scenario,
            "seed": self.seed,
            "params": self.params,
            "env": self.env,
            "budget": self.budget,
        }


@dataclass(frozen=True)
class StudySpec:
    name: str
    description: str
    scenarios: list[str]
    seeds: list[int]
    env: dict
    budget: dict
    methods: list[dict]
    sha256: str
    device: str = "cpu"  # where the runs train (`sbdata.device`, unless --device overrides it); not in run ids

    def runs(self) -> list[RunSpec]:
        """Every (method grid point, scenario, seed), in spec order."""
        out = []
        for m in self.methods:
            axes = {k: _axis_values(k, v) for k, v in m.items() if k not in METHOD_KEYS}
            keys = sorted(axes)
            budget = {**self.budget, **m.get("budget", {})}
            budget = {k: v for k, v in budget.items() if OPTIONAL_BUDGET.get(k, object()) != v}
            for values in itertools.product(*(axes[k] for k in keys)):
                params = dict(zip(keys, values, strict=True))
                for scenario in m.get("scenarios", self.scenarios):
                    for seed in m.get("seeds", self.seeds):
                        out.append(RunSpec(m["name"], m["algorithm"], scenario, seed, params, self.env, budget))
        return out


METHOD_KEYS = {"name", "algorithm", "scenarios", "seeds", "budget"}  # a method's keys that are not grid axes
# the axes one value of which is itself a list of numbers
VECTOR_AXES = ("reward_weights", "reward_weights_unoccupied", "water_bounds_k", "air_bounds_k")


def _axis_values(key: str, value) -> list:
    """The grid values of one axis: a list is a grid (a list of lists for the vector-valued keys)."""
    if key in VECTOR_AXES:
        return value if value and isinstance(value[0], list) else [value]
    return value if isinstance(value, list) else [value]


def _check_keys(where: str, got: set, allowed: set) -> None:
    unknown = sorted(got - allowed)
    if unknown:
        raise StudySpecError(f"{where}: unknown key(s) {unknown}; allowed are {sorted(allowed)}")


def _check_budget(where: str, budget) -> dict:
    """A budget table's keys and values checked; returns it."""
    if not isinstance(budget, dict):
        raise StudySpecError(f"{where}: must be a table of {sorted(BUDGET_KEYS)}, got {budget!r}")
    _check_keys(where, set(budget), BUDGET_KEYS)
    for k, v in budget.items():
        if k in OPTIONAL_BUDGET:
            if not isinstance(v, bool):
                raise StudySpecError(f"{where}: {k} must be true or false, got {v!r}")
        elif isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise StudySpecError(f"{where}: {k} must be a whole number >= 1, got {v!r}")
    return budget


def read_spec(path: str | Path) -> StudySpec:
    """Parse and check a study spec; `StudySpecError` names the first problem."""
    path = Path(path)
    try:
        raw_bytes = path.read_bytes()
        raw = tomllib.loads(raw_bytes.decode())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise StudySpecError(f"cannot read study spec {path}: {exc}") from exc
    where = f"study spec {path}"
    _check_keys(where, set(raw), TOP_KEYS)
    for key in ("name", "scenarios", "seeds", "methods"):
        if key not in raw:
            raise StudySpecError(f"{where}: missing key {key!r}")
    for key in ("scenarios", "methods"):
        if not isinstance(raw[key], list) or not raw[key]:
            raise StudySpecError(f"{where}: {key} must be a non-empty list, got {raw[key]!r}")
    if not isinstance(raw.get("env", {}), dict):
        raise StudySpecError(f"{where}: [env] must be a table of environment keywords")
    for sc in raw["scenarios"]:
        if sc not in SCENARIOS:
            raise StudySpecError(f"{where}: unknown scenario {sc!r}; known are {sorted(SCENARIOS)}")
    seeds = raw["seeds"]
    bad = not isinstance(seeds, list) or not seeds
    if bad or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds):
        raise StudySpecError(f"{where}: seeds must be a non-empty list of whole numbers >= 0, got {seeds!r}")
    budget = {**DEFAULT_BUDGET, **_check_budget(f"{where} [budget]", raw.get("budget", {}))}
    try:
        device = check_device(raw.get("device", "cpu"))
    except DeviceError as exc:
        raise StudySpecError(f"{where}: {exc}") from None
    names = set()
    for i, m in enumerate(raw["methods"]):
        mwhere = f"{where} [[methods]] #{i + 1}"
        if "name" not in m or "algorithm" not in m:
            raise StudySpecError(f"{mwhere}: needs a name and an algorithm")
        if m["name"] in names:
            raise StudySpecError(f"{mwhere}: method name {m['name']!r} is used twice")
        names.add(m["name"])
        algo = m["algorithm"]
        _check_budget(f"{mwhere} budget", m.get("budget", {}))
        for sc in m.get("scenarios", []):
            if sc not in raw["scenarios"]:
                raise StudySpecError(f"{mwhere}: scenario {sc!r} is not one of the study's {raw['scenarios']}")
        if "scenarios" in m and not m["scenarios"]:
            raise StudySpecError(f"{mwhere}: scenarios, when given, must name at least one scenario")
        if "seeds" in m and (
            not isinstance(m["seeds"], list) or not m["seeds"] or not set(m["seeds"]) <= set(raw["seeds"])
        ):
            raise StudySpecError(
                f"{mwhere}: seeds, when given, must be a non-empty subset of the study's {raw['seeds']}"
            )
        for key, value in m.items():
            if key not in METHOD_KEYS and isinstance(value, list) and not value:
                raise StudySpecError(f"{mwhere}: axis {key!r} is an empty list; give at least one value")
        if algo == "sac":
            _check_keys(f"{mwhere} (sac)", set(m) - METHOD_KEYS, SAC_AXES)
        elif algo in ALGORITHMS:
            _check_keys(f"{mwhere} ({algo})", set(m) - METHOD_KEYS, OFFLINE_AXES)
            if "dataset" not in m:
                raise StudySpecError(f"{mwhere}: offline method {algo!r} needs a dataset mix")
        else:
            raise StudySpecError(f"{mwhere}: unknown algorithm {algo!r}; choose sac or one of {', '.join(ALGORITHMS)}")
    spec = StudySpec(
        name=str(raw["name"]),
        description=str(raw.get("description", "")),
        scenarios=list(raw["scenarios"]),
        seeds=list(seeds),
        env=dict(raw.get("env", {})),
        budget=budget,
        methods=list(raw["methods"]),
        sha256=hashlib.sha256(raw_bytes).hexdigest(),
        device=device,
    )
    seen: dict[str, RunSpec] = {}
    for run in spec.runs():
        if run.run_id in seen:
            raise StudySpecError(
                f"{where}: method {run.method!r} on {run.scenario}, seed {run.seed} ({run.params}) appears twice "
                "(a seed, scenario or axis value listed twice); each run must be distinct"
            )
        seen[run.run_id] = run
        try:
            run.check()
        except (TypeError, ValueError, AttributeError, KeyError) as exc:
            raise StudySpecError(f"{where}: method {run.method!r} on {run.scenario} ({run.params}): {exc}") from exc
    return spec
