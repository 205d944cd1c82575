"""sbdata: a fast, batched re-implementation of Google sbsim's SB1 building for HVAC RL.

Importing the package registers the Gymnasium ids `sbdata/SB1-v0` (the `sb1-summer` scenario),
`sbdata/SB1Winter-v1` (`sb1-winter`) and `sbdata/SB1Shoulder-v1` (`sb1-shoulder`); all take the
keywords of `sbdata.env.EnvConfig`. `sbdata/SB1Winter-v0` and `sbdata/SB1Shoulder-v0` are those
scenarios with sbsim's 160 kW reward cap, which their building exceeds (docs/calibration.md).
`sbdata/SB1RealisticWinter-v0`, `sbdata/SB1RealisticSummer-v0` and `sbdata/SB1RealisticShoulder-v0` are the
same days on the realistic physics profile (`sb1-realistic-winter`, `-summer`, `-shoulder`; docs/physics.md), and
`sbdata/SB1Realistic<Climate>Days-v0` and `sbdata/SB1Realistic<Climate>Week-v0` its day-sampling and week scenarios
(`sb1-realistic-<climate>-days`, `-week`).
"""

import gymnasium as _gym

__version__ = "0.2.0"

_SBSIM_CAP = {"reward_max_electricity_w": 160_000.0}
for _id, _scenario, _extra in (
    ("sbdata/SB1-v0", "sb1-summer", {}),
    ("sbdata/SB1Winter-v0", "sb1-winter", _SBSIM_CAP),
    ("sbdata/SB1Winter-v1", "sb1-winter", {}),
    ("sbdata/SB1Shoulder-v0", "sb1-shoulder", _SBSIM_CAP),
    ("sbdata/SB1Shoulder-v1", "sb1-shoulder", {}),
    ("sbdata/SB1RealisticWinter-v0", "sb1-realistic-winter", {}),
    ("sbdata/SB1RealisticSummer-v0", "sb1-realistic-summer", {}),
    ("sbdata/SB1RealisticShoulder-v0", "sb1-realistic-shoulder", {}),
    *(
        (f"sbdata/SB1Realistic{_climate.title()}{_kind.title()}-v0", f"sb1-realistic-{_climate}-{_kind}", {})
        for _climate in ("winter", "summer", "shoulder")
        for _kind in ("days", "week")
    ),
):
    _gym.register(
        id=_id,
        entry_point="sbdata.env:SB1Env",
        vector_entry_point="sbdata.env:SB1VectorEnv",
        kwargs={"scenario": _scenario, **_extra},
    )
