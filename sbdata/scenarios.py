"""Named scenarios: the building, weather, day, physics, action bounds and reset field of an experiment.

`sb1-summer` is the paper's setup (2023-07-06 00:00 US/Pacific, 288 steps, sbsim physics, 15-20 °C).
`sb1-winter` is a January weekday on sbsim's unused 273-283 K sinusoid, where comfort binds.

sbsim's SB1 reset field (`reset_temps.npy`) and floor plan are not public. By default a scenario is
*calibrated* (docs/calibration.md): the generated plan's end offices are 10 m wide and the reset
field is a 3-day conditioned spin-up at 296 K (`sbdata.sim.spinup`). `calibrated=False` gives the
uncalibrated variant: the generator's default plan and a uniform 294 K start, like the reference runs.

`sb1-realistic-winter`, `-summer` and `-shoulder` are the same days on the realistic physics profile
(`sbdata.sim.profiles`): a building that can hold comfort, so their floors hold it (`comfort_limit_pct`).
The `Scenario` dataclass itself is in `sbdata.scenario`; this module names them, builds them and finds their
reset fields and zone networks.
"""

from __future__ import annotations

import os
from datetime import date, timedelta
from functools import lru_cache
from pathlib import Path

import numpy as np

from sbdata.jsonfiles import write_json
from sbdata.scenario import STEPS_PER_DAY, TIME_ZONE, Scenario, ScenarioError  # noqa: F401 (re-exported)
from sbdata.sim.config import RewardConfig
from sbdata.sim.inputs.clock import utc_offset_hours
from sbdata.sim.physics import Physics
from sbdata.sim.profiles import get_profile
from sbdata.sim.simulator import Building, make_building
from sbdata.sim.thermal.projection import ProjectedModel
from sbdata.sim.thermal.zone_model import ZoneParams

DATA_DIR = Path(__file__).parent / "data"


# The reward's electricity cap in every scenario but sb1-summer. Running itself, the building draws up to
# 284 kW (constant 310 K water, 300 K air, sb1-winter-days; docs/calibration.md), so sbsim's 160 kW, which
# sb1-summer never reaches (92 kW), would saturate C2 and C3 for 8-65% of the steps and hide most of a
# policy's cost from the reward.
REWARD_CAP_W = 300_000.0

SCENARIOS: dict[str, Scenario] = {
    "sb1-summer": Scenario(
        name="sb1-summer",
        description="SB1 summer weekday (the paper's day): 2023-07-06 US/Pacific, outdoor 15-20 °C",
        start_local="2023-07-06T00:00",
        sinusoid_k=(288.15, 293.15),
    ),
    "sb1-winter": Scenario(
        name="sb1-winter",
        description="SB1 winter weekday: 2023-01-12 US/Pacific, outdoor 0-10 °C (sbsim's 273-283 K sinusoid)",
        start_local="2023-01-12T00:00",
        sinusoid_k=(273.15, 283.15),
        reward_max_electricity_w=REWARD_CAP_W,
    ),
    "sb1-shoulder": Scenario(
        name="sb1-shoulder",
        description="SB1 spring weekday: 2023-04-13 US/Pacific, outdoor 8-16 °C",
        start_local="2023-04-13T00:00",
        sinusoid_k=(281.15, 289.15),
        reward_max_electricity_w=REWARD_CAP_W,
    ),
}


def _family(climate: str, low_high: tuple[float, float], first: str, seed: int, words: str) -> dict[str, Scenario]:
    """A climate's day-sampling scenario (28 days from `first`, every 4th held out) and the held-out week
    after it, both on one continuous 35-day run under daily weather, on the 2-mode zone network."""
    run = dict(
        sinusoid_k=low_high,
        weather_model="daily",
        weather_seed=seed,
        run_start=first,
        run_days=35,
        reward_max_electricity_w=REWARD_CAP_W,
        zone_modes=2,  # the network with 2 modes a zone (docs/validation.md); their v1/v2 datasets pin 0
    )
    week = (date.fromisoformat(first) + timedelta(days=28)).isoformat()
    return {
        f"sb1-{climate}-days": Scenario(
            name=f"sb1-{climate}-days",
            description=f"SB1, one {words} day per episode, drawn from 21 training days of 28 from {first} "
            "(every 4th held out for evaluation), day-to-day weather",
            start_local=f"{first}T00:00",
            sample_days=28,
            **run,
        ),
        f"sb1-{climate}-week": Scenario(
            name=f"sb1-{climate}-week",
            description=f"SB1, the {words} week after sb1-{climate}-days' days ({week}, Monday to Sunday), "
            "day-to-day weather",
            start_local=f"{week}T00:00",
            days=7,
            zone_network=f"sb1-{climate}-days",
            **run,
        ),
    }


SCENARIOS.update(_family("winter", (273.15, 283.15), "2023-01-02", 1, "winter"))
SCENARIOS.update(_family("summer", (288.15, 293.15), "2023-07-03", 2, "summer"))
SCENARIOS.update(_family("shoulder", (281.15, 289.15), "2023-04-03", 3, "spring"))

# The realistic building's reward cap: the most it draws under a constant action is 49.5 kW (sb1-realistic-summer,
# 292.5 K supply air, its fans at full flow beside the cooling coil; docs/calibration.md)
REALISTIC_REWARD_CAP_W = 60_000.0
# and of the days and week scenarios, whose day-to-day weather has hotter days: 86.3 kW (sb1-realistic-summer-week)
REALISTIC_DAYS_REWARD_CAP_W = 90_000.0
REALISTIC_COMFORT_LIMIT_PCT = 5.0  # the realistic building can hold comfort: its floor keeps >= 95% inside the band


def _realistic(base: Scenario) -> Scenario:
    """`base` on the realistic physics profile (`sbdata.sim.profiles`): the same days, weather and bounds, named
    `sb1-realistic-...`; node-mean zone networks with interior-mass nodes (no modes)."""
    name = base.name.replace("sb1-", "sb1-realistic-", 1)
    network = base.zone_network and base.zone_network.replace("sb1-", "sb1-realistic-", 1)
    words = base.description.replace(
        "SB1", "SB1 on the realistic physics (real materials, interior mass, gains, sun, sized plant)", 1
    )
    return base.replace(
        name=name, description=words, physics="realistic", zone_network=network, zone_modes=0,
        reward_max_electricity_w=REALISTIC_REWARD_CAP_W if base.run_start is None else REALISTIC_DAYS_REWARD_CAP_W,
        comfort_limit_pct=REALISTIC_COMFORT_LIMIT_PCT,
    )  # fmt: skip


REALISTIC_BASES = (  # the sbsim scenarios with a realistic twin
    *("sb1-winter", "sb1-summer", "sb1-shoulder"),
    *(f"sb1-{climate}-{kind}" for climate in ("winter", "summer", "shoulder") for kind in ("days", "week")),
)
SCENARIOS.update({s.name: s for s in map(_realistic, [SCENARIOS[n] for n in REALISTIC_BASES])})
RESET_KINDS = ("operational", "conditioned")
# Scenario settings newer than the published records, each with the value that runs what ran before it
# existed: digests leave a setting out at that value, so they stay what they were.
SETTINGS_ADDED_LATER = {"zone_modes": 0, "comfort_limit_pct": None, "zone_model": "network"}
ZONE_MODELS = ("network", "projected")


HELD_OUT_SEED_BASE = 50_000  # held-out occupancy seeds are 50,000 + i; dataset recipes may not use them
HELD_OUT_MAX = 1_000


def held_out_seeds(n: int) -> list[int]:
    """The first `n` held-out occupancy seeds (`sbdata evaluate`; never used by a dataset recipe)."""
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= HELD_OUT_MAX:
        raise ScenarioError(f"the number of held-out days must be a whole number in [1, {HELD_OUT_MAX}], got {n!r}")
    return list(range(HELD_OUT_SEED_BASE, HELD_OUT_SEED_BASE + n))


def get_scenario(name: str | Scenario, **changes) -> Scenario:
    """The scenario `name` (or a `Scenario`), with `changes` applied."""
    if isinstance(name, Scenario):
        base = name
    elif name in SCENARIOS:
        base = SCENARIOS[name]
    else:
        raise ScenarioError(f"unknown scenario {name!r}: known scenarios are {', '.join(SCENARIOS)}")
    sc = base.replace(**changes) if changes else base
    if sc.reset not in RESET_KINDS:
        raise ScenarioError(f"unknown reset field {sc.reset!r}: allowed are {', '.join(RESET_KINDS)}")
    if sc.weather_model not in ("sinusoid", "daily"):
        raise ScenarioError(f"unknown weather model {sc.weather_model!r}: allowed are sinusoid and daily")
    if isinstance(sc.zone_modes, bool) or not isinstance(sc.zone_modes, int) or sc.zone_modes < 0:
        raise ScenarioError(f"zone_modes must be a whole number >= 0, got {sc.zone_modes!r}")
    if sc.zone_model not in ZONE_MODELS:
        raise ScenarioError(f"unknown zone model {sc.zone_model!r}: allowed are {', '.join(ZONE_MODELS)}")
    if sc.zone_model == "projected" and (sc.physics != "realistic" or sc.run_start is None or sc.zone_modes):
        raise ScenarioError(
            f"{sc.name}: the projected zone model is of the realistic profile's direct solve with interior mass, "
            "for its day-sampling scenarios and their weeks (sb1-realistic-<climate>-days, -week), with its own "
            f"modes (zone_modes 0); this scenario has physics {sc.physics!r}"
            + ("" if sc.run_start else ", no continuous run")
            + (f", zone_modes {sc.zone_modes}" if sc.zone_modes else "")
        )
    limit = sc.comfort_limit_pct
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int | float) or not 0 <= limit <= 100):
        raise ScenarioError(f"comfort_limit_pct must be a percentage in [0, 100] or None, got {limit!r}")
    if sc.run_start is not None:
        _check_run(sc)
    return sc


def _check_run(sc: Scenario) -> None:
    """A run-based scenario's days lie in its run, and the run's days are all 24 h long (no DST change)."""
    dates = sc.run_dates()
    if sc.reset != "operational" or not sc.calibrated:
        raise ScenarioError(f"{sc.name}: days from a continuous run need the calibrated operational reset")
    start = sc.start_local[:10]
    if start not in dates or dates.index(start) + sc.days > len(dates):
        raise ScenarioError(f"{sc.name}: its {sc.days} day(s) from {start} are not all within the run {dates[0]}..")
    if sc.sample_days and (sc.days != 1 or start != dates[0] or sc.sample_days > len(dates)):
        raise ScenarioError(f"{sc.name}: day sampling needs one-day episodes from the run's first of its days")
    starts = np.array([sc.date_start_utc(d) for d in dates + [_next_day(dates[-1])]])
    if not np.all(np.diff(starts) == 86400.0):
        raise ScenarioError(f"{sc.name}: the run {dates[0]}..{dates[-1]} crosses a daylight-saving change")


def _next_day(iso: str) -> str:
    return (date.fromisoformat(iso) + timedelta(days=1)).isoformat()


def cache_dir() -> Path:
    """Where generated artefacts live: $SBDATA_CACHE, else ~/.cache/sbdata."""
    return Path(os.environ.get("SBDATA_CACHE", Path.home() / ".cache" / "sbdata"))


def zone_params_path(scenario: Scenario) -> Path | None:
    """The zone network fitted for the scenario (`<plan_key>-<scenario>.npz`, else one for its whole plan;
    with zone_modes, only the scenario's own).

    The cache (`sbdata fit-zone` output) comes before the networks shipped with the package. A projected
    model (`zone_model` "projected") is the scenario's own too.
    """
    own = scenario.zone_modes or scenario.zone_model != "network"
    stems = (scenario.network_name(),) if own else (scenario.network_name(), scenario.plan_key())
    for base in (cache_dir() / "zone", DATA_DIR / "zone"):
        for stem in stems:
            path = base / f"{stem}.npz"
            if path.exists():
                return path
    return None


@lru_cache(maxsize=8)
def _load_zone_params(path: str) -> ZoneParams | ProjectedModel:
    if path.endswith("-projected.npz"):
        return ProjectedModel.load(path)
    return ZoneParams.load(path)


@lru_cache(maxsize=4)
def _plan(scenario: Scenario) -> np.ndarray:
    return scenario.plan()


def build(
    scenario: Scenario,
    fidelity: str = "zone",
    physics: Physics | None = None,
    zone_params: ZoneParams | ProjectedModel | None = None,
) -> Building:
    """The scenario's building at `fidelity` ("zone" or "grid"); `zone_params` overrides the installed network
    (or, with `zone_model` "projected", the projected model).

    physics: switches in place of the scenario's profile's (its building, plant and gains configurations stay)."""
    profile = get_profile(scenario.physics)
    params = zone_params
    if fidelity == "zone" and params is None:
        path = zone_params_path(scenario)
        if path is None and scenario.zone_modes and not (scenario.sample_days or scenario.zone_network):
            raise ScenarioError(
                f"no zone network with {scenario.zone_modes} modes a zone for {scenario.name}: networks with modes "
                "are fitted for day-sampling scenarios (`sbdata fit-zone sb1-<climate>-days --modes N`) and their weeks"
            )
        if path is None and scenario.zone_model == "projected":
            raise ScenarioError(
                f"no projected zone model for {scenario.name}: build it with `sbdata fit-zone "
                f"{scenario.zone_network or scenario.name} --projected` (it writes to {cache_dir() / 'zone'}), "
                "or use fidelity='grid'"
            )
        if path is None:
            raise ScenarioError(
                f"no fitted zone network for plan {scenario.plan_key()!r}: fit one with `sbdata fit-zone "
                f"{scenario.zone_network or scenario.name}{'' if scenario.calibrated else ' --uncalibrated'}"
                f"{'' if scenario.plan_scale == 1.0 else f' --plan-scale {scenario.plan_scale:g}'}"
                f"{f' --modes {scenario.zone_modes}' if scenario.zone_modes else ''}` "
                f"(it writes to {cache_dir() / 'zone'}), or use fidelity='grid'"
            )
        params = _load_zone_params(str(path))
    reward = RewardConfig(max_electricity_rate_w=scenario.reward_max_electricity_w)
    return make_building(
        _plan(scenario),
        scenario.weather(),
        physics or profile.physics,
        profile.building,
        fidelity=fidelity,
        zone_params=params,
        reward=reward,
        gains=profile.gains,
        plant=profile.plant,
    )


def reset_field(scenario: Scenario, building: Building, progress: bool = False) -> float | np.ndarray:
    """The scenario's initial thermal state for `building`.

    Uncalibrated: the uniform temperature. Calibrated, zone fidelity: the shipped or cached node
    temperatures of the spin-up field. Calibrated, grid fidelity: the spin-up field itself, computed
    once (a few minutes at full size) and cached.
    """
    if not scenario.calibrated:
        return scenario.uniform_reset_k
    if scenario.run_start is not None:
        return day_reset_fields(scenario, building, progress)[scenario.run_dates().index(scenario.start_local[:10])]
    if building.fidelity == "zone":
        nodes = _stored_nodes(scenario, building.thermal.n)
        if nodes is not None:
            return nodes
        field = grid_reset_field(scenario, progress=progress)
        return building.thermal.field_to_nodes(field)[0]
    return grid_reset_field(scenario, progress=progress)


def _stored_nodes(scenario: Scenario, n_nodes: int) -> np.ndarray | None:
    """The scenario's reset state(s) for a network of `n_nodes` (node temperatures K, then any modes'
    coefficients), from the cache or the package's data (None: neither has the file)."""
    found = []
    for base in (cache_dir() / "reset", DATA_DIR / "reset"):
        path = base / f"{scenario.reset_states_name()}.npz"
        if path.exists():
            with np.load(path) as d:
                nodes = d["nodes"]
            if nodes.shape[-1] == n_nodes:
                return nodes
            found.append(f"{path} ({nodes.shape[-1]})")
    if found:
        modes = f" --modes {scenario.zone_modes}" if scenario.zone_modes else ""
        modes = " --projected" if scenario.zone_model == "projected" else modes
        raise ScenarioError(
            f"{scenario.name}: the stored reset states do not fit its zone network of {n_nodes} state values: "
            f"{', '.join(found)}; they come from another network: refit with `sbdata fit-zone "
            f"{scenario.zone_network or scenario.name}{modes}`, "
            "which writes the network and its reset states together"
        )
    return None


def day_reset_fields(scenario: Scenario, building: Building, progress: bool = False) -> np.ndarray:
    """The reset field of every day of the scenario's continuous run, in `run_dates()` order: (days, nodes)
    node temperatures at zone fidelity (shipped or cached), (days, H, W) grids at grid fidelity."""
    if building.fidelity == "zone":
        nodes = _stored_nodes(scenario, building.thermal.n)
        return nodes if nodes is not None else building.thermal.field_to_nodes(grid_run_fields(scenario, progress))
    return grid_run_fields(scenario, progress)


def grid_run_fields(scenario: Scenario, progress: bool = False) -> np.ndarray:
    """The (days, H, W) float32 fields at the start of each day of the scenario's continuous run: one
    operational run of the grid (spin-up, then every day of the run), computed once and cached."""
    from sbdata.policies import make_policy
    from sbdata.sim.spinup import operational_spinup

    path = cache_dir() / "reset" / f"{scenario.reset_key()}-grid.npy"
    if path.exists():
        return np.load(path)
    first = scenario.date_start_utc(scenario.run_start)
    policy = make_policy(scenario.spinup_policy, utc_offset_h=utc_offset_hours(first))
    fields, days = operational_spinup(
        build(scenario, fidelity="grid"),
        first,
        scenario.spinup_days,
        policy,
        scenario.spinup_start_k,
        progress=progress,
        snapshots=scenario.run_days,
    )
    _save(path, fields, scenario, days)
    return fields


def grid_reset_field(scenario: Scenario, progress: bool = False) -> np.ndarray:
    """The calibrated (H, W) spin-up field of the scenario, from the cache or computed and cached."""
    from sbdata.sim.spinup import conditioned_spinup, operational_spinup

    if scenario.run_start is not None:
        return grid_run_fields(scenario, progress)[scenario.run_dates().index(scenario.start_local[:10])]
    path = cache_dir() / "reset" / f"{scenario.reset_key()}-grid.npy"
    if path.exists():
        return np.load(path)
    building = build(scenario, fidelity="grid")
    if scenario.reset == "conditioned":
        field = conditioned_spinup(
            building, scenario.start_utc, scenario.conditioned_days, scenario.spinup_hold_k, progress=progress
        )
    else:
        from sbdata.policies import make_policy

        policy = make_policy(scenario.spinup_policy, utc_offset_h=utc_offset_hours(scenario.start_utc))
        field, days = operational_spinup(
            building, scenario.start_utc, scenario.spinup_days, policy, scenario.spinup_start_k, progress=progress
        )
        _save(path, field, scenario, days)
        return field
    _save(path, field, scenario)
    return field


def _save(path: Path, field: np.ndarray, scenario: Scenario, days: list[dict] | None = None) -> None:
    """Cache a grid field (atomically) and, for an operational run, its daily statistics beside it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if days is not None:
        write_json(path.with_name(f"{scenario.reset_key()}-spinup.json"), {"scenario": scenario.name, "days": days})
    tmp = path.with_suffix(".tmp.npy")
    np.save(tmp, field)
    os.replace(tmp, path)
