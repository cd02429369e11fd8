"""Your own policy or predictor in the benchmarks: a ``module:callable`` name or an entry point.

Two ways to get ranked next to the built-ins, without editing this package:

* **A ``module:callable`` name** wherever the benchmarks take a policy or predictor name
  (``warehouse-bench tables --table 3 --policies classic-km mypkg.policies:make_policy``). The
  module is imported (it must be importable: installed, or on ``PYTHONPATH``) and the callable is
  registered under that very name, so the rows in the results store and the leaderboard carry it.
* **An entry point** in your package's metadata, found on every run::

      [project.entry-points."warehouse_bench.policies"]
      my-policy = "mypkg.policies:make_policy"
      [project.entry-points."warehouse_bench.predictors"]
      my-model = "mypkg.models:make_model"

A policy callable takes keyword options and returns an allocator (an object with the
``warehouse_env.sim.allocation.Allocator`` interface, like ``allocators.make("classic-km")``); a
predictor callable returns an unfitted ``predictors.Predictor``. Plug-ins are registered in each
worker process too: a cell carries the name, and resolving it there imports the module.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any

__all__ = ["POLICY_GROUP", "PREDICTOR_GROUP", "ensure_policy", "ensure_predictor", "load_callable"]

POLICY_GROUP = "warehouse_bench.policies"
PREDICTOR_GROUP = "warehouse_bench.predictors"
_LOADED_GROUPS: set[str] = set()
RL_PREFIXES = ("ppo:", "residual-ppo:", "maskable-ppo:")  # trained agents, played in the env


def is_plugin_name(name: str) -> bool:
    """Whether ``name`` is a ``module:callable`` reference (``ppo:FILE`` policies, and
    ``residual-ppo:`` / ``maskable-ppo:`` ones, are not)."""
    return ":" in name and not name.startswith(RL_PREFIXES)


def load_callable(spec: str) -> Callable[..., Any]:
    """Imports ``module:callable`` (the callable may be dotted: ``module:Class.create``).

    Raises:
        ValueError: The name is malformed, the module does not import, or the attribute is not
            there or not callable; the message says which.
    """
    module_name, _, attribute = spec.partition(":")
    if not module_name or not attribute:
        raise ValueError(f"{spec!r}: expected 'module:callable', e.g. 'mypkg.policies:make'")
    try:
        target: Any = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"{spec!r}: module {module_name!r} does not import ({err})") from err
    for part in attribute.split("."):
        try:
            target = getattr(target, part)
        except AttributeError:
            raise ValueError(f"{spec!r}: {module_name} has no attribute {attribute!r}") from None
    if not callable(target):
        raise ValueError(f"{spec!r}: {attribute} is not callable")
    return target


def _load_entry_points(group: str, register: Callable[[str, Callable[..., Any]], None]) -> None:
    if group in _LOADED_GROUPS:
        return
    for point in entry_points(group=group):
        try:
            register(point.name, point.load())
        except Exception as err:  # a broken plug-in must say so, not hide
            raise ValueError(
                f"entry point {point.name!r} of {group} ({point.value}) failed to load: {err}"
            ) from err
    _LOADED_GROUPS.add(group)  # only once every entry point loaded


def _register_policy(name: str, factory: Callable[..., Any]) -> None:
    import allocators

    if name not in allocators.available():
        allocators.register(name, factory)


def _register_predictor(name: str, factory: Callable[..., Any]) -> None:
    import predictors

    if name not in predictors.available():
        predictors.register(name, factory)


def ensure_policy(name: str) -> None:
    """Makes ``allocators.make(name)`` work for a plug-in name (a no-op for built-ins).

    Raises:
        ValueError: A ``module:callable`` that does not resolve, or an unknown plain name.
    """
    import allocators

    _load_entry_points(POLICY_GROUP, _register_policy)
    if name.startswith(RL_PREFIXES) or name in allocators.available():
        return
    if is_plugin_name(name):
        _register_policy(name, load_callable(name))
        return
    raise ValueError(
        f"unknown policy {name!r}; available: {', '.join(allocators.available())}, "
        "ppo:MODEL.zip, residual-ppo:MODEL.zip, maskable-ppo:MODEL.zip, or module:callable"
    )


def ensure_predictor(name: str) -> None:
    """Makes ``predictors.make(name)`` work for a plug-in name (a no-op for built-ins).

    Raises:
        ValueError: A ``module:callable`` that does not resolve, or an unknown plain name.
    """
    import predictors

    _load_entry_points(PREDICTOR_GROUP, _register_predictor)
    if name in predictors.available():
        return
    if is_plugin_name(name):
        factory = load_callable(name)
        _register_predictor(name, factory)
        # A checkpoint records the predictor's own name; register the factory under it too, so
        # that predictors.load() of a plug-in's checkpoint finds it (in any process).
        own = getattr(factory(), "name", None)
        if isinstance(own, str) and own:
            _register_predictor(own, factory)
        return
    raise ValueError(
        f"unknown predictor {name!r}; available: {', '.join(predictors.available())}, "
        "or module:callable"
    )
