"""The dwell-km tuning study: its settings parse as simulate's options, its grid is valid."""

from __future__ import annotations

import pytest

from benchmarks.studies.dwell_tuning import DEFAULT_GRID, parse_setting
from warehouse_env.sim.dwell_plan import DwellConfig


def test_parse_setting__casts_numbers_and_none_like_simulate_options() -> None:
    assert parse_setting("rule=sqrt,per_sector=2,fleet_share=none,horizon_frames=10") == {
        "rule": "sqrt",
        "per_sector": 2,
        "fleet_share": None,
        "horizon_frames": 10,
    }
    assert parse_setting("rule=proportional,fleet_share=0.4") == {
        "rule": "proportional",
        "fleet_share": 0.4,
    }
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_setting("rule")


def test_default_grid__every_setting_is_a_valid_distinct_dwell_config() -> None:
    settings = [parse_setting(text) for text in DEFAULT_GRID]
    configs = [DwellConfig(**options) for options in settings]
    assert len(set(configs)) == len(configs) == len(DEFAULT_GRID)
