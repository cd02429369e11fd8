"""The one policy label of tables, leaderboard and results page (benchmarks.labels)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.labels import agent_name, policy_label


def test_policy_label__plain_options_and_predictor() -> None:
    assert policy_label({"policy": "null-km"}) == "null-km"
    options = {"rematch": True, "age_weight": 0.5}
    classic = {"policy": "classic-km", "options": options}
    assert policy_label(classic) == policy_label(classic, qualified=True)
    assert policy_label(classic) == "classic-km (rematch, age 0.5)"
    held = {"policy": "hybrid-km", "options": {"hold_s": 300}}
    assert policy_label(held) == policy_label(held, qualified=True) == "hybrid-km [hold_s=300]"
    assert policy_label({**held, "predictor": "tdtgcn"}) == "hybrid-km (tdtgcn) [hold_s=300]"
    hybrid = {"policy": "hybrid-km", "predictor": "tdtgcn", "train_loss": "mse", "horizon": 10}
    assert policy_label(hybrid) == "hybrid-km (tdtgcn, mse loss)"


def test_policy_label__qualified_adds_budget_horizon_and_variant() -> None:
    config = {"policy": "hybrid-km", "predictor": "tdtgcn", "horizon": 10,
              "checkpoint": "checkpoints/small-10-seed0-tdtgcn-e2-w1000-d7-mse.pt"}  # fmt: skip
    assert policy_label(config, qualified=True) == "hybrid-km (tdtgcn, e2-w1000-d7-mse) h=10"
    fitted = {"policy": "hybrid-km", "predictor": "historical-average", "history_days": 7.0}
    assert policy_label(fitted, qualified=True) == "hybrid-km (historical-average, 7 days)"
    variant = {"policy": "hybrid-km", "horizon": 5, "variant": "v0", "options": {"x": 1}}
    assert policy_label(variant, qualified=True) == "hybrid-km h=5 [v0]"
    assert policy_label({"policy": "oracle-km", "horizon": 10}, qualified=True) == "oracle-km h=10"


def test_policy_label__an_agent_is_named_by_the_name_given_at_training(tmp_path: Path) -> None:
    model = tmp_path / "run3" / "best_model.zip"
    model.parent.mkdir()
    policy = f"residual-ppo:{model}"
    assert agent_name(policy) is None  # no settings file: no name
    assert policy_label({"policy": policy}) == "residual-ppo:run3/best_model.zip"
    assert policy_label({"policy": policy}, qualified=True) == "residual-ppo:run3/best_model.zip"
    model.with_suffix(".json").write_text(json.dumps({"kind": "residual-ppo", "name": "flowy"}))
    assert agent_name(policy) == "flowy"
    config = {"policy": policy, "agent": agent_name(policy)}
    assert policy_label(config) == policy_label(config, qualified=True) == "residual-ppo:flowy"
    assert agent_name("classic-km") is None


def test_agent_name__settings_that_are_not_json_are_a_clear_error(tmp_path: Path) -> None:
    model = tmp_path / "m.zip"
    model.with_suffix(".json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        agent_name(f"maskable-ppo:{model}")


def test_save_agent__last_model_is_named_apart_from_the_agent(tmp_path: Path) -> None:
    from benchmarks.rl.agents import save_agent

    class Model:
        def save(self, path: str) -> None:
            Path(f"{path}.zip").write_bytes(b"zip")

    settings = {"kind": "residual-ppo", "name": "flowy"}
    best = save_agent(Model(), tmp_path / "best_model.zip", settings)
    last = save_agent(Model(), tmp_path / "last_model.zip", settings)
    assert agent_name(f"residual-ppo:{best}") == "flowy"
    assert agent_name(f"residual-ppo:{last}") == "flowy/last_model"
    assert settings["name"] == "flowy"  # the caller's settings are left alone


def test_plan_table3__two_agents_with_one_name_are_refused(tmp_path: Path) -> None:
    from benchmarks.tables.plans import SCALES, plan_table3

    policies = []
    for folder in ("a", "b"):
        model = tmp_path / folder / "best_model.zip"
        model.parent.mkdir()
        model.with_suffix(".json").write_text(json.dumps({"name": "same"}))
        policies.append(f"residual-ppo:{model}")
    with pytest.raises(ValueError, match="would share the row 'residual-ppo:same'"):
        plan_table3(SCALES["smoke"], "historical-average", policies, (10,))
