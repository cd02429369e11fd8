"""The registry of allocation policies: one module per policy registers itself here."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from warehouse_env.sim.allocation import Allocator

_FACTORIES: dict[str, Callable[..., Allocator]] = {}


def register(name: str, factory: Callable[..., Allocator]) -> None:
    """Makes ``make(name, **kwargs)`` call ``factory(**kwargs)``."""
    if name in _FACTORIES and _FACTORIES[name] is not factory:
        raise ValueError(f"an allocator called {name!r} is already registered")
    _FACTORIES[name] = factory


def available() -> list[str]:
    """Registered policy names, sorted."""
    _load_builtins()
    return sorted(_FACTORIES)


def make(name: str, **kwargs: Any) -> Allocator:
    """Builds the policy registered as ``name``.

    Raises:
        ValueError: For an unknown name, listing the known ones, or an option the policy does not
            take (naming the policy and the options given, as ``predictors.make`` does).
    """
    _load_builtins()
    if name not in _FACTORIES:
        raise ValueError(f"unknown allocator {name!r}; available: {', '.join(sorted(_FACTORIES))}")
    if not kwargs:  # nothing to be invalid: a TypeError would be a bug, raised as it is
        return _FACTORIES[name]()
    try:
        return _FACTORIES[name](**kwargs)
    except TypeError as err:  # an unexpected keyword, from the factory or the class it builds
        raise ValueError(f"{name}: invalid options {sorted(kwargs)}: {err}") from err


def _load_builtins() -> None:
    # Importing the policy modules registers them.
    from allocators import (  # noqa: F401
        clairvoyant_km,
        classic_km,
        dwell_km,
        greedy,
        hybrid_km,
        null_km,
    )
