"""sbsim's 53 SB1 observation features (spec §8), batched, and the paper's 61-feature Fourier variant.

Features come in sbsim's order and normalisation: AHU fields, boiler fields, the VAV histograms and
the time and auxiliary features. The time features use the simulator's UTC clock, as sbsim's do.
The Fourier variant replaces the four time features (#46-49) by hour-of-day harmonics 1-4 and
day-of-week harmonics 1-2 (12 features), giving 61.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# (mean, std) of sbsim's normalizer map for the fields SB1 observes (spec Appendix B).
COOLING_REQUEST = (100.0, 5.0)
DIFFERENTIAL_PRESSURE_SETPOINT = (83810.269540, np.sqrt(14889040.603647))
OUTSIDE_AIR_FLOW = (3.701930, np.sqrt(20.300565))
OUTSIDE_AIR_TEMP = (291.244931, np.sqrt(12.904175))
SUPPLY_AIR_SETPOINT = (289.329414, np.sqrt(3.186769))
SUPPLY_FAN_SPEED = (26.543748, np.sqrt(575.094979))
SUPPLY_WATER_SETPOINT = (320.261985, np.sqrt(240.195517))
SUPPLY_WATER_SENSOR = (321.520315, np.sqrt(658.413066))

DAMPER_BINS = np.array([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
FLOW_SETPOINT_BINS = np.array([0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 0.9])
ZONE_TEMP_BINS = np.arange(285.0, 304.0, 1.0)
OCCUPANCY_NORMALIZATION = 125.0  # the SAC notebook's occupancy_normalization_constant

SBSIM_NAMES = (
    [
        "cooling_request_count",
        "differential_pressure_setpoint",
        "discharge_fan_speed_percentage_command",
        "outside_air_flowrate_sensor",
        "outside_air_temperature_sensor",
        "supply_air_cooling_temperature_setpoint",
        "supply_air_flowrate_sensor",
        "supply_air_heating_temperature_setpoint",
        "supply_fan_speed_percentage_command",
        "heating_request_count",
        "supply_water_setpoint",
        "supply_water_temperature_sensor",
    ]
    + [f"supply_air_damper_percentage_command_h_{b:.2f}" for b in DAMPER_BINS]
    + [f"supply_air_flowrate_setpoint_h_{b:.2f}" for b in FLOW_SETPOINT_BINS]
    + [f"zone_air_temperature_sensor_h_{b:.2f}" for b in ZONE_TEMP_BINS]
    + ["hod_cos_000", "hod_sin_000", "dow_cos_000", "dow_sin_000"]
    + ["comfort_mode_now", "comfort_mode_soon", "num_occupants"]
)
FOURIER_NAMES = (
    SBSIM_NAMES[:46]
    + [f"hod_{f}_{k}" for k in range(1, 5) for f in ("cos", "sin")]
    + [f"dow_{f}_{k}" for k in range(1, 3) for f in ("cos", "sin")]
    + SBSIM_NAMES[50:]
)
OBSERVATION_SETS = {"sbsim": SBSIM_NAMES, "fourier": FOURIER_NAMES}


@dataclass
class Readings:
    """What the devices report at an observation time, batched over B buildings."""

    t_utc: np.ndarray  # (B,) observation time
    outside_k: np.ndarray  # (B,)
    ahu_flow: np.ndarray  # (B,) kg/s
    ahu_max_flow: float
    air_setpoint_k: np.ndarray  # (B,)
    cooling_setpoint_k: float
    water_setpoint_k: np.ndarray  # (B,)
    water_sensor_k: np.ndarray  # (B,)
    heating_requests: np.ndarray  # (B,)
    damper: np.ndarray  # (B, Z)
    zone_sensor_k: np.ndarray  # (B, Z) VAV zone readings (0 K before the first step)
    comfort_now: np.ndarray  # (B,) bool
    comfort_soon: np.ndarray  # (B,) bool
    occupants: np.ndarray  # (B,) people counted by the observation's occupancy query
    occupancy_normalization: float = OCCUPANCY_NORMALIZATION


def histogram(values: np.ndarray, bins: np.ndarray) -> np.ndarray:
    """sbsim's HistogramReducer: fractions of values per bin; values clipped to [b_0, b_-1] (B, len(bins))."""
    b, n = values.shape
    nb = len(bins)
    if np.array_equal(bins, bins[0] + np.arange(nb)):  # 1-wide bins from an integer: floor is exact
        idx = np.floor(values - bins[0]).astype(np.int64)
    else:
        idx = np.searchsorted(bins, values, side="right") - 1  # below b_0 gives -1, clipped into bin 0 next
    np.clip(idx, 0, nb - 1, out=idx)
    idx += (np.arange(b) * nb)[:, None]
    return np.bincount(idx.ravel(), minlength=b * nb).reshape(b, nb) / n


def _time_features(t_utc: np.ndarray, hod_harmonics: int, dow_harmonics: int) -> np.ndarray:
    seconds = np.mod(t_utc, 86400.0)
    weekday = np.mod(np.floor(t_utc / 86400.0) + 3.0, 7.0)  # 1970-01-01 was a Thursday; Monday = 0
    cols = []
    for k in range(1, hod_harmonics + 1):
        a = 2.0 * np.pi * k * seconds / 86400.0
        cols += [np.cos(a), np.sin(a)]
    for k in range(1, dow_harmonics + 1):
        a = 2.0 * np.pi * k * weekday / 7.0
        cols += [np.cos(a), np.sin(a)]
    return np.stack(cols, axis=1)


_AHU_MEAN = np.array(
    [
        COOLING_REQUEST[0],
        DIFFERENTIAL_PRESSURE_SETPOINT[0],
        0.0,
        OUTSIDE_AIR_FLOW[0],
        OUTSIDE_AIR_TEMP[0],
        SUPPLY_AIR_SETPOINT[0],
        0.0,
        SUPPLY_AIR_SETPOINT[0],
        SUPPLY_FAN_SPEED[0],
        0.0,
        SUPPLY_WATER_SETPOINT[0],
        SUPPLY_WATER_SENSOR[0],
    ]
)
_AHU_STD = np.array(
    [
        COOLING_REQUEST[1],
        DIFFERENTIAL_PRESSURE_SETPOINT[1],
        1.0,
        OUTSIDE_AIR_FLOW[1],
        OUTSIDE_AIR_TEMP[1],
        SUPPLY_AIR_SETPOINT[1],
        1.0,
        SUPPLY_AIR_SETPOINT[1],
        SUPPLY_FAN_SPEED[1],
        1.0,
        SUPPLY_WATER_SETPOINT[1],
        SUPPLY_WATER_SENSOR[1],
    ]
)


def observe(r: Readings, kind: str = "sbsim") -> np.ndarray:
    """Observation vectors (B, 53) for "sbsim" or (B, 61) for "fourier", float32."""
    if kind not in OBSERVATION_SETS:
        raise ValueError(f"unknown observation set {kind!r}: allowed are {sorted(OBSERVATION_SETS)}")
    b, z = r.damper.shape
    harmonics = (1, 1) if kind == "sbsim" else (4, 2)
    n_time = 2 * sum(harmonics)
    out = np.empty((b, 46 + n_time + 3))
    fan = r.ahu_flow / r.ahu_max_flow
    raw = out[:, :12]
    raw[:, 0] = z
    raw[:, 1] = 10_000.0
    raw[:, 2] = fan
    raw[:, 3] = 0.7 * r.ahu_flow
    raw[:, 4] = r.outside_k
    raw[:, 5] = r.cooling_setpoint_k
    raw[:, 6] = r.ahu_flow
    raw[:, 7] = r.air_setpoint_k
    raw[:, 8] = fan
    raw[:, 9] = r.heating_requests
    raw[:, 10] = r.water_setpoint_k
    raw[:, 11] = r.water_sensor_k
    raw -= _AHU_MEAN
    raw /= _AHU_STD
    out[:, 12:18] = histogram(r.damper, DAMPER_BINS)
    out[:, 18:27] = 0.0
    out[:, 18] = 1.0  # every VAV reports a 0.035 flow setpoint: the first bin
    out[:, 27:46] = histogram(r.zone_sensor_k, ZONE_TEMP_BINS)
    out[:, 46 : 46 + n_time] = _time_features(r.t_utc, *harmonics)
    c = r.occupancy_normalization
    out[:, -3] = r.comfort_now
    out[:, -2] = r.comfort_soon
    out[:, -1] = (np.floor(r.occupants) - c) / (c + 1.0)
    return out.astype(np.float32)


def observation_bounds(kind: str, n_zones: int) -> tuple[np.ndarray, np.ndarray]:
    """Finite (low, high) bounds of every feature for a Box space."""
    names = OBSERVATION_SETS[kind]
    low = np.full(len(names), -np.inf)
    high = np.full(len(names), np.inf)

    def z(stats: tuple[float, float], lo: float, hi: float) -> tuple[float, float]:
        return (lo - stats[0]) / stats[1], (hi - stats[0]) / stats[1]

    fixed = {
        "cooling_request_count": z(COOLING_REQUEST, 0.0, float(n_zones)),
        "differential_pressure_setpoint": z(DIFFERENTIAL_PRESSURE_SETPOINT, 0.0, 1e5),
        "discharge_fan_speed_percentage_command": (0.0, 1.0),
        "outside_air_flowrate_sensor": z(OUTSIDE_AIR_FLOW, 0.0, 100.0),
        "outside_air_temperature_sensor": z(OUTSIDE_AIR_TEMP, 173.15, 373.15),
        "supply_air_cooling_temperature_setpoint": z(SUPPLY_AIR_SETPOINT, 273.15, 323.15),
        "supply_air_flowrate_sensor": (0.0, 100.0),
        "supply_air_heating_temperature_setpoint": z(SUPPLY_AIR_SETPOINT, 273.15, 323.15),
        "supply_fan_speed_percentage_command": z(SUPPLY_FAN_SPEED, 0.0, 1.0),
        "heating_request_count": (0.0, float(n_zones)),
        "supply_water_setpoint": z(SUPPLY_WATER_SETPOINT, 273.15, 373.15),
        "supply_water_temperature_sensor": z(SUPPLY_WATER_SENSOR, 0.0, 400.0),
        "comfort_mode_now": (0.0, 1.0),
        "comfort_mode_soon": (0.0, 1.0),
    }
    for i, name in enumerate(names):
        if name in fixed:
            low[i], high[i] = fixed[name]
        elif "_h_" in name:
            low[i], high[i] = 0.0, 1.0
        elif name.startswith(("hod_", "dow_")):
            low[i], high[i] = -1.0, 1.0
        elif name == "num_occupants":
            low[i], high[i] = -1.0, 1e4
    return low.astype(np.float32), high.astype(np.float32)


def fourier_from_sbsim(obs: np.ndarray, t_utc: np.ndarray) -> np.ndarray:
    """Fourier-set observations (..., 61) from sbsim-set ones (..., 53) and their UTC times (...)."""
    obs = np.asarray(obs)
    if obs.shape[-1] != len(SBSIM_NAMES):
        raise ValueError(f"expected {len(SBSIM_NAMES)} sbsim features, got {obs.shape[-1]}")
    flat_t = np.asarray(t_utc, np.float64).reshape(-1)
    time = _time_features(flat_t, 4, 2).reshape(*obs.shape[:-1], 12)
    return np.concatenate([obs[..., :46], time, obs[..., 50:]], axis=-1).astype(np.float32)
