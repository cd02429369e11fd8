"""The one name of a policy's row, everywhere: ``simulate``, the quickstart, the tables, the
leaderboard and the results page.

:func:`policy_label` reads a cell's configuration (or the few keys a single run has) and names
the policy with what tells its rows apart:

* a policy with options, e.g. ``classic-km (rematch, age 0.5)`` or ``hybrid-km [hold_s=300]``;
* hybrid-km with its predictor, e.g. ``hybrid-km (tdtgcn, mse loss)``;
* a trained RL agent by the **name given at training** (``--name`` of the training scripts,
  saved in the agent's settings file beside the model and copied into each cell as ``agent``),
  e.g. ``residual-ppo:flow-oracle`` (its ``last_model`` beside it: ``flow-oracle/last_model``);
  an agent saved without a name falls back to its folder and file,
  ``residual-ppo:residual_small/best_model.zip``.

``qualified=True`` (the leaderboard, which ranks every entry of a group in one table) adds what a
table shows in columns of its own: the predictor's training budget, the horizon, and a Table VI
ablation variant by its name.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from benchmarks.rl.ppo import env_settings_path, resolve_model

__all__ = ["AGENT_PREFIXES", "agent_name", "policy_label"]

AGENT_PREFIXES = ("ppo", "residual-ppo", "maskable-ppo")


def agent_name(policy: str) -> str | None:
    """The name an RL agent (``residual-ppo:MODEL.zip`` ...) was given at training, read from the
    settings file saved beside the model; None for other policies or an agent without a name.

    Raises:
        ValueError: The settings file exists but is not a JSON object.
    """
    kind, sep, model = policy.partition(":")
    if not sep or kind not in AGENT_PREFIXES:
        return None
    settings = env_settings_path(resolve_model(model))
    if not settings.is_file():
        return None
    try:
        data = json.loads(settings.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{settings}: the agent's settings are not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{settings}: the agent's settings must be a JSON object")
    name = data.get("name")
    return str(name) if name else None


def _options_text(policy: str, options: Mapping[str, Any]) -> str:
    """What a policy's options add to its name: classic-km's in words (``rematch, age 0.5``),
    any other's as ``[key=value, ...]``."""
    if not options:
        return ""
    if policy == "classic-km":
        parts = (["rematch"] if options.get("rematch") else []) + (
            [f"age {options['age_weight']:g}"] if options.get("age_weight") else []
        )
        return f" ({', '.join(parts)})" if parts else ""
    return " [" + ", ".join(f"{k}={v}" for k, v in sorted(options.items())) + "]"


def _agent_label(policy: str, config: Mapping[str, Any]) -> str | None:
    kind, sep, model = policy.partition(":")
    if not sep or kind not in AGENT_PREFIXES:
        return None
    if config.get("agent"):
        return f"{kind}:{config['agent']}"
    return f"{kind}:{'/'.join(Path(model).parts[-2:])}"


def _budget(config: Mapping[str, Any]) -> str:
    """The hybrid-km predictor's training budget: its checkpoint's ``e2-w1000-d7`` tag, else the
    days of past it was fitted on."""
    if config.get("checkpoint"):
        stem = Path(str(config["checkpoint"])).stem
        found = re.search(r"e\d+-w[^-]+-d[^-]+(-m[as]e)?$", stem)
        return ", " + (found.group(0) if found else stem)
    if config.get("history_days") is not None:
        return f", {config['history_days']:g} days"
    return ""


def policy_label(config: Mapping[str, Any], *, qualified: bool = False) -> str:
    """The row name of the policy of ``config`` (a cell's configuration, or at least its
    ``policy`` and ``options``).

    Args:
        config: ``policy``; optionally ``options``, ``predictor``, ``train_loss``, ``agent``
            and, for ``qualified``, ``checkpoint``, ``history_days``, ``horizon``, ``variant``.
        qualified: Add the predictor's budget, the horizon and the ablation variant (the
            leaderboard's entries); the tables show these in columns instead.
    """
    policy = str(config["policy"])
    options = config.get("options") or {}
    agent = _agent_label(policy, config)
    label = agent if agent is not None else policy
    if policy == "hybrid-km" and config.get("predictor"):
        if qualified:
            label += f" ({config['predictor']}{_budget(config)})"
        else:
            loss = f", {config['train_loss']} loss" if config.get("train_loss") else ""
            label += f" ({config['predictor']}{loss})"
    if qualified and config.get("horizon") is not None:
        label += f" h={config['horizon']}"
    if qualified and config.get("variant") and options:
        return label + f" [{config['variant']}]"  # a Table VI ablation variant, by its name
    return label + _options_text(policy, options)
