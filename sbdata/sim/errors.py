"""Exceptions raised by the simulator. Each names the bad value and what is allowed."""


class SimulationError(Exception):
    """Base class for every error the simulator raises on purpose."""


class FloorPlanError(SimulationError, ValueError):
    """A floor plan that sbsim could not simulate (unknown code, no zones, bad geometry)."""


class WeatherError(SimulationError, ValueError):
    """Weather data that does not cover the simulated time, or cannot be read."""


class SetpointError(SimulationError, ValueError):
    """A setpoint that is NaN, of the wrong shape, or outside what the device accepts."""


class WaterBelowOutsideError(SimulationError):
    """The boiler's supply water is colder than the outside air (sbsim's `water_temp < outside_temp`).

    sbsim guards its tank heat-loss formula with a bare assert; here it is a named error that
    carries both temperatures (K) and the simulated time (ISO 8601, UTC).
    """

    def __init__(self, water_temp_k: float, outside_temp_k: float, time_utc: str, batch_index: int = 0):
        self.water_temp_k = float(water_temp_k)
        self.outside_temp_k = float(outside_temp_k)
        self.time_utc = time_utc
        self.batch_index = batch_index
        super().__init__(
            f"water_temp {self.water_temp_k:.3f} K < outside_temp {self.outside_temp_k:.3f} K "
            f"at {time_utc} (building {batch_index}): the boiler's supply water may not be colder "
            "than the outside air; raise the water setpoint"
        )
