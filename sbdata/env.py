"""Gymnasium environments: `SB1Env` (one building) and `SB1VectorEnv` (B buildings in one batched step).

Both are thin shells over `EnvCore`, which keeps a batch of simulator states and turns actions in
[-1, 1] into native setpoints, steps, and builds observations and infos. `SB1VectorEnv` follows
gymnasium 1.0's vector semantics: next-step autoreset (the step after an episode ends returns the
reset observation, reward 0, and no termination), batched spaces, infos as dicts of arrays.
Sub-env i of a vector env reset with `seed=s` behaves exactly like `SB1Env` reset with `seed=s+i`.
"""

from __future__ import annotations

import dataclasses
from datetime import UTC, datetime
from zoneinfo import ZoneInfo

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from sbdata.env_config import EnvConfig, make_config
from sbdata.observations import Readings, observation_bounds, observe, time_features
from sbdata.scenarios import ScenarioError, build, day_reset_fields, reset_field
from sbdata.sim.errors import SimulationError
from sbdata.sim.simulator import SimState, reset, step

ACTION_TOLERANCE = 1e-5  # sbsim's normalizer rejects |a| > 1 + 1e-5

INFO_KEYS = {
    "electricity_cost_usd": "true electricity cost of the step, USD",
    "gas_cost_usd": "natural-gas cost of the step, USD",
    "co2_kg": "carbon of the step (electricity + gas), kg CO2",
    "electricity_cost_capped_usd": "electricity cost at the rate capped at the reward's cap (what C2 sees), USD",
    "blower_power_w": "AHU fans, W",
    "ahu_thermal_power_w": "the AHU's heating and cooling electricity, W: sbsim's plant counts |heating or cooling of "
    "the supply air| as electricity; the sized plant, its cooling coil's over its COP (and a heat pump's)",
    "pump_power_w": "boiler pump, W",
    "boiler_gas_w": "boiler natural gas, W",
    "electricity_rate_w": "fans + |AHU thermal| + pump, W",
    "water_setpoint_k": "boiler supply-water setpoint applied, K",
    "air_setpoint_k": "AHU supply-air heating setpoint applied, K",
    "water_clipped": "1 if the water setpoint was raised to the outdoor temperature (water_below_outside='clip')",
    "outside_temp_k": "outdoor temperature at the end of the step, K",
    "mean_zone_temp_k": "mean zone air temperature at the end of the step, K",
    "min_zone_temp_k": "coldest zone at the end of the step, K",
    "max_zone_temp_k": "warmest zone at the end of the step, K",
    "heating_zones": "VAVs in HEAT mode",
    "occupants": "people in the building at the end of the step",
    "occupied_zones": "zones with someone in them",
    "comfort_violations": "occupied zones outside the thermostat window",
    "C1": "normalised productivity regret term of the reward",
    "C2": "normalised energy cost term (capped)",
    "C3": "normalised carbon term (capped)",
    "discount": "the environment's discount for this step (sbsim: 0.9)",
    "time_utc": "UTC epoch seconds at the end of the step",
    "step": "steps taken this episode",
}
"""Keys of every step's `info`, with units; both envs add `local_time` (ISO 8601 string, US/Pacific)."""

RENDER_MODES = ("rgb_array",)


class ActionError(ValueError):
    """An action outside [-1, 1], not finite or of the wrong shape."""


class RenderModeError(TypeError, ScenarioError):
    """A render mode the envs do not draw (a TypeError too, so callers that probe for one, as
    stable-baselines3's `make_vec_env` does with "rgb_array", can fall back)."""


class EnvCore:
    """B simulated buildings with the env's action mapping, observations and infos."""

    def __init__(self, config: EnvConfig, batch: int) -> None:
        self.config = config
        self.scenario = config.resolve()
        building = build(self.scenario, config.fidelity)
        rc = building.reward
        try:
            if config.reward_weights is not None:
                p, e, c = config.reward_weights
                rc = dataclasses.replace(rc, productivity_weight=p, energy_cost_weight=e, carbon_emission_weight=c)
            if config.reward_weights_unoccupied is not None:
                rc = dataclasses.replace(rc, unoccupied_weights=config.reward_weights_unoccupied)
        except ValueError as exc:
            raise ScenarioError(str(exc)) from exc
        building = dataclasses.replace(building, reward=rc)
        self.building = building
        self.batch = batch
        self.n_steps = self.scenario.n_steps
        self.initial = reset_field(self.scenario, building)
        self.dates = self.scenario.run_dates()  # day sampling: the run's dates, and each one's reset field
        self.day_fields = day_reset_fields(self.scenario, building) if self.scenario.sample_days else None
        wl, wh = self.scenario.water_bounds_k
        al, ah = self.scenario.air_bounds_k
        self.action_low = np.array([wl, al])
        self.action_span = np.array([wh - wl, ah - al])
        low, high = observation_bounds(config.observation, building.n_zones)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.state: SimState | None = None
        self.time = np.empty((0, 0, 0))  # (1 or B, N + 1, features) time features, set at reset

    # --- actions -----------------------------------------------------------------------------

    def native(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Native (water, air) setpoints (B,) of actions (B, 2) in [-1, 1]; `ActionError` otherwise."""
        raw = np.asarray(actions)
        if raw.dtype.kind not in "fiu":  # bool, complex, strings and objects are not setpoints
            raise ActionError(f"actions must be real numbers, got an array of dtype {raw.dtype}")
        a = raw.astype(np.float64)
        if a.shape != (self.batch, 2):
            raise ActionError(f"actions must have shape ({self.batch}, 2) for this env, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ActionError(f"actions must be finite, got {a[~np.isfinite(a).all(axis=1)][0].tolist()}")
        bad = np.abs(a) > 1.0 + ACTION_TOLERANCE
        if bad.any():
            row = int(np.flatnonzero(bad.any(axis=1))[0])
            raise ActionError(f"action {a[row].tolist()} (building {row}) is outside [-1, 1]")
        native = self.action_low + (a + 1.0) * 0.5 * self.action_span
        return native[:, 0], native[:, 1]

    def _ahu_electricity(self, out: dict) -> np.ndarray:
        """The AHU's thermal electricity (W): |Q_AHU| on sbsim's plant; on the sized plant everything electric but
        its fans and pump (the cooling coil over its COP, a heat pump), so fans + AHU + pump add up to the rate."""
        if self.building.terminals is None:
            return np.abs(out["q_ahu_w"])
        return np.maximum(out["electricity_rate_w"] - out["blower_power_w"] - out["pump_power_w"], 0.0)

    # --- reset and step ----------------------------------------------------------------------

    def episode_dates(self, seeds: list[int], dates: list[str] | None = None) -> list[str] | None:
        """Each episode's date: `dates` if given (any of the sampled dates, training or held out), else drawn
        from the seed among the training dates; None for a scenario without day sampling."""
        sc = self.scenario
        if not sc.sample_days:
            if dates is not None:
                raise ScenarioError(f"{sc.name} has no day sampling: its episodes start {sc.start_local}")
            return None
        if dates is None:
            return [sc.episode_date(s) for s in seeds]
        dates = [str(d) for d in dates]
        if len(dates) != len(seeds):
            raise ScenarioError(f"need one date per episode: got {len(dates)} dates for {len(seeds)} episodes")
        allowed = sc.sampled_dates()
        bad = [d for d in dates if d not in allowed]
        if bad:
            raise ScenarioError(f"{bad[0]} is not one of {sc.name}'s days ({allowed[0]} to {allowed[-1]})")
        return dates

    def reset(self, seeds: list[int], dates: list[str] | None = None) -> np.ndarray:
        """New episodes, one per seed (it drives that episode's occupants and shuffle, and with day sampling
        its date unless `dates` name them); their observations."""
        dates = self.episode_dates(seeds, dates)
        start, initial = self.scenario.start_utc, self.initial
        if dates is not None:
            start = np.array([self.scenario.date_start_utc(d) for d in dates])
            initial = self.day_fields[[self.dates.index(d) for d in dates]]
        self.episode_date = dates
        s = self.state = reset(
            self.building,
            start,
            len(seeds),
            initial,
            seeds=seeds,
            n_steps=self.n_steps,
            occupancy_seeds=seeds,
        )
        b, hv = self.batch, self.building.hvac
        # Time features of every step, computed once: a batch that shares one clock shares one row.
        t = s.exo.t
        rows = t[:1] if (t == t[0]).all() else t
        self.time = time_features(rows.ravel(), self.config.observation).reshape(rows.shape[0], rows.shape[1], -1)
        r = Readings(
            time=self.time[:, 0],
            outside_k=s.exo.outside_k[:, 0],
            ahu_flow=np.zeros(b),
            ahu_max_flow=hv.ahu_max_air_flow,
            air_setpoint_k=s.air_setpoint,
            cooling_setpoint_k=hv.ahu_cooling_setpoint_k,
            water_setpoint_k=s.water_setpoint,
            water_sensor_k=s.water_sensor,
            heating_requests=np.zeros(b),
            damper=np.full((b, self.building.n_zones), 0.1),
            zone_sensor_k=s.zone_sensor,
            comfort_now=s.exo.comfort[:, 0],
            comfort_soon=s.exo.comfort_soon[:, 0],
            occupants=s.exo.occupancy_obs[:, 0].sum(axis=1).astype(np.float64),
            occupancy_normalization=self.config.occupancy_normalization,
        )
        return observe(r, self.config.observation)

    def done(self) -> np.ndarray:
        return self.state.k >= self.n_steps

    def frame(self, i: int) -> np.ndarray:
        """Building i drawn as an RGB frame (H, W, 3) uint8: zone air by temperature (12-32 °C)."""
        from sbdata.render import floor_image

        if self.state is None:
            raise SimulationError("call reset() before render()")
        fp = self.building.floorplan
        if self.building.fidelity == "grid":
            return floor_image(fp, cell_temp_k=self.state.temp[i])
        return floor_image(fp, zone_temp_k=self.state.zone_temp[i])

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step every building: (obs (B, F), reward (B,), truncated (B,), info of (B,) arrays)."""
        if self.state is None:
            raise SimulationError("call reset() before step()")
        done = self.done()
        if done.any():
            row = int(np.flatnonzero(done)[0])
            raise SimulationError(f"episode {row} has ended after {self.n_steps} steps: call reset() first")
        water, air = self.native(actions)
        s = self.state
        out = step(self.building, s, water, air, clip_water=self.config.water_below_outside == "clip")
        k = s.k
        k0 = int(k[0])  # every episode of a core is at the same step: they reset together
        hv = self.building.hvac
        obs = observe(
            Readings(
                time=self.time[:, k0],
                outside_k=out["outside_temp_reward"],
                ahu_flow=out["ahu_air_flow"],
                ahu_max_flow=hv.ahu_max_air_flow,
                air_setpoint_k=out["air_setpoint_k"],
                cooling_setpoint_k=hv.ahu_cooling_setpoint_k,
                water_setpoint_k=out["water_setpoint_k"],
                water_sensor_k=out["boiler_supply_water_sensor"],
                heating_requests=out["boiler_heating_request_count"],
                damper=out["damper"],
                zone_sensor_k=s.zone_sensor,
                comfort_now=s.exo.comfort[:, k0],
                comfort_soon=s.exo.comfort_soon[:, k0],
                occupants=out["occupants_obs"],
                occupancy_normalization=self.config.occupancy_normalization,
            ),
            self.config.observation,
        )
        info = {
            "electricity_cost_usd": out["electricity_cost_usd"],
            "gas_cost_usd": out["gas_cost_usd"],
            "co2_kg": out["co2_kg"],
            "electricity_cost_capped_usd": out["electricity_cost_capped_usd"],
            "blower_power_w": out["blower_power_w"],
            "ahu_thermal_power_w": self._ahu_electricity(out),
            "pump_power_w": out["pump_power_w"],
            "boiler_gas_w": out["boiler_gas_w"],
            "electricity_rate_w": out["electricity_rate_w"],
            "water_setpoint_k": out["water_setpoint_k"],
            "air_setpoint_k": out["air_setpoint_k"],
            "water_clipped": out["water_clipped"].astype(np.float64),
            "outside_temp_k": out["outside_temp_reward"],
            "mean_zone_temp_k": out["mean_zone_temp_k"],
            "min_zone_temp_k": out["min_zone_temp_k"],
            "max_zone_temp_k": out["max_zone_temp_k"],
            "heating_zones": out["boiler_heating_request_count"],  # a VAV's valve is open only when heating
            "occupants": out["occupants_reward"],
            "occupied_zones": out["occupied_zones"].astype(np.float64),
            "comfort_violations": out["comfort_violations"].astype(np.float64),
            "C1": out["C1"],
            "C2": out["C2"],
            "C3": out["C3"],
            "discount": np.full(self.batch, self.config.env_discount),
            "time_utc": out["t_end"],
            "step": np.full(self.batch, float(k0)),
        }
        return obs, out["reward"].astype(np.float64), k >= self.n_steps, info


def _local_time(t_utc: float) -> str:
    return datetime.fromtimestamp(t_utc, UTC).astimezone(ZoneInfo("US/Pacific")).isoformat()


def _local_times(t_utc: np.ndarray) -> np.ndarray:
    """ISO local times (object array) of UTC epoch seconds (B,); one conversion per distinct time."""
    values, inverse = np.unique(np.asarray(t_utc, np.float64), return_inverse=True)
    return np.array([_local_time(float(v)) for v in values], dtype=object)[inverse]


def _check_render_mode(render_mode: str | None) -> str | None:
    """`render_mode` if it is None or one the envs draw; a `RenderModeError` otherwise."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise RenderModeError(f"unknown render_mode {render_mode!r}: allowed are None and {', '.join(RENDER_MODES)}")
    return render_mode


def _with_masks(info: dict[str, np.ndarray], batch: int) -> dict[str, np.ndarray]:
    """Gymnasium's vector-info convention: every key gets a `_key` mask of the envs that set it (all)."""
    out = dict(info)
    for key in info:
        out[f"_{key}"] = np.ones(batch, bool)
    return out


class SB1Env(gym.Env):
    """One SB1 building as a Gymnasium env (see `EnvConfig` for the keywords).

    Action: Box(-1, 1, (2,)) = [supply-water setpoint, AHU supply-air heating setpoint], mapped
    linearly onto the scenario's bounds (default 310-355 K and 285-300 K). Observation: sbsim's 53
    features (or 61 with observation="fourier"). Reward: sbsim's 3C regret reward in [-1, 0].
    An episode is the scenario's days x 288 steps of 300 s; its last step returns truncated=True.
    `reset(seed=s)` seeds that episode's occupants (and the grid's shuffle); without a seed the next
    episode seed comes from the env's own generator. info: `INFO_KEYS` plus `local_time`.
    render_mode="rgb_array": `render()` returns the floor plan coloured by zone air temperature.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(self, render_mode: str | None = None, **kwargs) -> None:
        self.render_mode = _check_render_mode(render_mode)
        self.core = EnvCore(make_config(**kwargs), batch=1)
        self.observation_space = self.core.observation_space
        self.action_space = self.core.action_space
        self.scenario = self.core.scenario

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        episode_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))
        date = (options or {}).get("date")
        obs = self.core.reset([episode_seed], None if date is None else [date])
        info = {"episode_seed": episode_seed, "local_time": _local_time(float(self.core.state.t[0]))}
        return obs[0], info

    def step(self, action):
        a = np.asarray(action)
        if a.shape != (2,):
            raise ActionError(f"action must have shape (2,), got {a.shape}")
        obs, reward, truncated, info = self.core.step(a[None, :])
        out = {k: float(v[0]) for k, v in info.items()}
        out["local_time"] = _local_time(out["time_utc"])
        return obs[0], float(reward[0]), False, bool(truncated[0]), out

    def render(self):
        """The current frame (H, W, 3) uint8 with render_mode="rgb_array"; None (with a warning) otherwise."""
        if self.render_mode is None:
            gym.logger.warn("render() was called without a render_mode: make the env with render_mode='rgb_array'")
            return None
        return self.core.frame(0)


class SB1VectorEnv(VectorEnv):
    """B SB1 buildings stepped together by the batch kernels, with gymnasium 1.0's next-step autoreset."""

    metadata = {"autoreset_mode": "next_step", "render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ScenarioError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        self.render_mode = _check_render_mode(render_mode)
        self.core = EnvCore(make_config(**kwargs), batch=num_envs)
        self.num_envs = num_envs
        self.single_observation_space = self.core.observation_space
        self.single_action_space = self.core.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.scenario = self.core.scenario
        self._rngs: list[np.random.Generator] = []
        self._autoreset = np.zeros(num_envs, bool)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ScenarioError(f"need {self.num_envs} seeds, got {len(seeds)}")
        if seed is not None or not self._rngs:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        episode = [
            int(s) if s is not None else int(r.integers(2**31 - 1)) for s, r in zip(seeds, self._rngs, strict=True)
        ]
        return self._reset_episodes(episode, (options or {}).get("dates"))

    def _reset_episodes(self, episode: list[int], dates: list[str] | None = None) -> tuple[np.ndarray, dict]:
        obs = self.core.reset(episode, dates)
        self._autoreset[:] = False
        info = {"episode_seed": np.array(episode), "local_time": _local_times(self.core.state.t)}
        return obs.copy(), _with_masks(info, self.num_envs)

    def step(self, actions):
        if self._autoreset.any():
            # Every episode has the same length, so all of them end together; they restart now and
            # this step's actions are ignored (gymnasium 1.0 next-step autoreset).
            obs, info = self._reset_episodes([int(r.integers(2**31 - 1)) for r in self._rngs])
            zeros = np.zeros(self.num_envs, bool)
            return obs, np.zeros(self.num_envs), zeros, zeros.copy(), info
        obs, reward, truncated, info = self.core.step(np.asarray(actions))
        info["local_time"] = _local_times(info["time_utc"])
        self._autoreset = truncated.copy()
        return obs.copy(), reward, np.zeros(self.num_envs, bool), truncated, _with_masks(info, self.num_envs)

    def render(self):
        """One frame (H, W, 3) uint8 per building with render_mode="rgb_array"; None (with a warning) otherwise."""
        if self.render_mode is None:
            gym.logger.warn("render() was called without a render_mode: make the env with render_mode='rgb_array'")
            return None
        return tuple(self.core.frame(i) for i in range(self.num_envs))
