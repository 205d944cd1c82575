"""`sbdata floor`: the Table 1 deterministic rows of a scenario, through the real entry point."""

from __future__ import annotations

import json

import pytest

from sbdata.cli import main
from sbdata.env import make_config
from sbdata.floor import format_floor, measure_floor


def test_floor_rows_and_decomposition(tiny_env):
    result = measure_floor(make_config(**tiny_env))
    rows = {r["row"]: r for r in result["rows"]}
    assert list(rows) == [
        "schedule",
        "schedule-sbsim",
        "min-action",
        "min-action-300K",
        "min-action-290K",
        "best-constant",
    ]
    # the scan includes the min-action setpoints, so the best constant day can only be cheaper
    assert rows["best-constant"]["total_cost_usd"] <= rows["min-action"]["total_cost_usd"] + 1e-9
    floor = rows["min-action"]
    assert result["floor_usd_per_day"] == floor["total_cost_usd"]
    for r in rows.values():
        if "error" in r:
            continue
        assert r["total_cost_usd"] == pytest.approx(r["electricity_cost_usd"] + r["gas_cost_usd"])
        parts = r["fans_cost_usd"] + r["ahu_thermal_cost_usd"] + r["pump_cost_usd"]
        assert parts == pytest.approx(r["electricity_cost_usd"], rel=1e-9)
        assert r["gap_to_floor_usd"] == pytest.approx(r["total_cost_usd"] - floor["total_cost_usd"])
    assert rows["min-action-300K"]["water_bounds_k"] == [300.0, 355.0]
    assert "water_temp 290.000 K < outside_temp" in rows["min-action-290K"]["error"]
    assert rows["schedule"]["water_bounds_k"] == [310.0, 355.0]
    assert "min-action-290K | 290-355 | error" in format_floor(result)


def test_floor_cli_json(tiny_env, capsys):
    main(["floor", "--plan-scale", str(tiny_env["plan_scale"]), "--uncalibrated", "--json"])
    result = json.loads(capsys.readouterr().out)
    assert result["scenario"] == "sb1-summer" and not result["calibrated"]
    assert result["rows"][2]["row"] == "min-action"


def test_floor_cli_unknown_scenario(tiny_env, capsys):
    with pytest.raises(SystemExit) as e:
        main(["floor", "--scenario", "sb9", "--plan-scale", "0.15", "--uncalibrated"])
    assert e.value.code == 2
    assert "unknown scenario 'sb9'" in capsys.readouterr().err
