"""sbsim's 53 SB1 observation features (spec §8), batched, and the paper's 61-feature Fourier variant.

Features come in sbsim's order and normalisation: AHU fields, boiler fields, the VAV histograms and
the time and auxiliary features. The time features use the simulator's UTC clock, as sbsim's do.
The Fourier variant replaces the four time features (#46-49) by hour-of-day harmonics 1-4 and
day-of-week harmonics 1-2 (12 features), giving 61.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import prange

from sbdata.sim.jit import batch_kernel, inline_kernel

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
_ZONE_BINS_UNIT = bool(np.array_equal(ZONE_TEMP_BINS, ZONE_TEMP_BINS[0] + np.arange(len(ZONE_TEMP_BINS))))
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

    time: np.ndarray  # (B, 4) or (B, 12) `time_features` of the observation time; one row if all share it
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


def time_features(t_utc: np.ndarray, kind: str = "sbsim") -> np.ndarray:
    """Time features (N, 4) for "sbsim" or (N, 12) for "fourier" of UTC epoch seconds (N,).

    Hour-of-day cos/sin harmonics (1, or 1-4) then day-of-week ones (1, or 1-2), on the UTC clock.
    """
    if kind not in OBSERVATION_SETS:
        raise ValueError(f"unknown observation set {kind!r}: allowed are {sorted(OBSERVATION_SETS)}")
    return _time_features(np.asarray(t_utc, np.float64), *((1, 1) if kind == "sbsim" else (4, 2)))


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


@inline_kernel
def _bin(value: float, bins: np.ndarray, unit_width: bool) -> int:
    """sbsim's HistogramReducer bin of a value: the last edge <= value, values outside clipped in.

    unit_width: the edges are consecutive integers, so the bin is floor(value - first edge), exactly.
    Otherwise the edges <= value are counted, without branches: VAV readings jump between bins.
    """
    n = bins.shape[0]
    if unit_width:
        i = int(np.floor(value - bins[0])) + 1 if value - bins[0] < n else n
    else:
        i = 0
        for k in range(n):  # the edges ascend, so this counts the edges <= value
            i += np.int64(bins[k] <= value)
    i -= 1
    i = 0 if i < 0 else i
    return n - 1 if i > n - 1 else i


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
    b = r.damper.shape[0]
    n_time = 4 if kind == "sbsim" else 12
    if r.time.shape not in ((b, n_time), (1, n_time)):
        raise ValueError(f"{kind!r} observations need ({b}, {n_time}) time features, got {r.time.shape}")
    out = np.empty((b, 46 + n_time + 3), np.float32)
    _fill(b)(
        out, r.ahu_flow, r.outside_k, r.air_setpoint_k, r.water_setpoint_k, r.water_sensor_k, r.heating_requests,
        r.ahu_max_flow, r.cooling_setpoint_k, r.damper, r.zone_sensor_k, r.time, r.comfort_now,
        r.comfort_soon, r.occupants, r.occupancy_normalization, DAMPER_BINS, ZONE_TEMP_BINS, _ZONE_BINS_UNIT, _AHU_MEAN,
        _AHU_STD,
    )  # fmt: skip
    return out


@batch_kernel
def _fill(out, ahu_flow, outside_k, air_sp, water_sp, water_sensor, heating_requests, ahu_max_flow, cooling_sp,
          damper, zone_sensor, time, comfort_now, comfort_soon, occupants, occupancy_normalization, damper_bins,
          zone_bins, zone_bins_unit, mean, std):  # fmt: skip
    """Write observations into `out` (B, F): the normalised AHU and boiler fields, the VAV histograms
    (fractions of the zones per bin), the time features and the comfort and occupancy features."""
    c = occupancy_normalization
    for b in prange(damper.shape[0]):
        raw = np.empty(12)
        counts = np.empty(max(damper_bins.shape[0], zone_bins.shape[0]), np.int64)
        flow = ahu_flow[b]
        fan = flow / ahu_max_flow
        raw[0] = damper.shape[1]
        raw[1] = 10_000.0
        raw[2] = fan
        raw[3] = 0.7 * flow
        raw[4] = outside_k[b]
        raw[5] = cooling_sp
        raw[6] = flow
        raw[7] = air_sp[b]
        raw[8] = fan
        raw[9] = heating_requests[b]
        raw[10] = water_sp[b]
        raw[11] = water_sensor[b]
        for i in range(12):
            out[b, i] = (raw[i] - mean[i]) / std[i]
        _histogram(out[b, 12:18], damper[b], damper_bins, False, counts)
        out[b, 18] = 1.0  # every VAV reports a 0.035 flow setpoint: all in the first of 9 bins
        out[b, 19:27] = 0.0
        _histogram(out[b, 27:46], zone_sensor[b], zone_bins, zone_bins_unit, counts)
        row = min(np.int64(b), time.shape[0] - 1)  # one shared row of time features, or one per building
        for i in range(time.shape[1]):
            out[b, 46 + i] = time[row, i]
        out[b, -3] = 1.0 if comfort_now[b] else 0.0
        out[b, -2] = 1.0 if comfort_soon[b] else 0.0
        out[b, -1] = (np.floor(occupants[b]) - c) / (c + 1.0)


@inline_kernel
def _histogram(out, values, bins, unit_width, counts):
    """sbsim's HistogramReducer: the fraction of `values` in each bin of `bins`, into `out` (counts: int scratch)."""
    for i in range(bins.shape[0]):
        counts[i] = 0
    for v in values:
        counts[_bin(v, bins, unit_width)] += 1
    for i in range(bins.shape[0]):
        out[i] = counts[i] / values.shape[0]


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
