"""The terms of Hybrid-KM's cost (paper section IV-B; :mod:`allocators.hybrid_km` says how
they combine): the forecast's confidence, the entropy score of the recent counts, the
uncertainty cost ``u`` and the expected saving of sending a robot to a predicted task."""

from __future__ import annotations

import numpy as np


def confidence_term(mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """``Con`` per sector: relative uncertainty of the expected count over the horizon.

    Args:
        mean: # (λ, H) expected tasks per frame.
        std: # (λ, H) their uncertainty.
    Returns:
        # (λ,) in [0, 1); 0 for a certain forecast.
    """
    spread = np.sqrt((np.asarray(std, dtype=np.float64) ** 2).sum(axis=1))
    expected = np.asarray(mean, dtype=np.float64).sum(axis=1)
    return np.divide(
        spread, expected + spread, out=np.zeros_like(spread), where=expected + spread > 0
    )


def entropy_score(counts: np.ndarray) -> np.ndarray:
    """``EnScore`` per sector: normalised Shannon entropy of the recent counts.

    Args:
        counts: # (frames, λ) tasks per frame, oldest first.
    Returns:
        # (λ,) in [0, 1]: 1 when the tasks are spread evenly over the frames, 0 when there are
        none or they all fell in one frame.
    """
    counts = np.asarray(counts, dtype=np.float64)
    frames = counts.shape[0]
    total = counts.sum(axis=0)
    p = np.divide(counts, total, out=np.zeros_like(counts), where=total > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -np.where(p > 0, p * np.log(p), 0.0).sum(axis=0)
    return h / np.log(frames) if frames > 1 else np.zeros(counts.shape[1])


def uncertainty_cost(con: np.ndarray, enscore: np.ndarray, mu: float) -> np.ndarray:
    """``u(T) = mu * Con(T) - (1 - mu) * EnScore(X_raw)`` per sector."""
    return mu * np.asarray(con) - (1.0 - mu) * np.asarray(enscore)


def expected_saving(
    distance_m: np.ndarray,
    arrival_s: np.ndarray,
    due_s: np.ndarray,
    station_m: np.ndarray,
    residual_m: np.ndarray,
    confidence: np.ndarray,
    speed_mps: float,
    misguide_weight: float,
    slack_weight: float,
) -> np.ndarray:
    """Metres of pickup distance a robot saves by serving a slot (:mod:`allocators.hybrid_km`).

    Args:
        distance_m: Distance from each robot to each slot's node. # (robots, slots)
        arrival_s: When each robot would be there. # (robots, slots)
        due_s: Each slot's due time. # (slots,)
        station_m: ``D_S`` of each slot's sector. # (slots,)
        residual_m: ``rho`` of each slot. # (slots,)
        confidence: ``q`` of each slot. # (slots,)
    Returns:
        # (robots, slots)
    """
    # In place on three (robots, slots) arrays, each operation as in
    #   late = (arrival - due)+ * speed;  slack = (due - arrival)+ * speed
    #   q * ((D_S - rho) - late)+ - ((1 - q) * kappa) * d - tau * slack
    # so the result is the same to the bit (a hot path at hundreds of robots).
    early = np.subtract(arrival_s, due_s[None, :])  # arrival - due
    value = np.maximum(0.0, early)
    value *= speed_mps  # late
    np.subtract((station_m - residual_m)[None, :], value, out=value)
    np.maximum(0.0, value, out=value)
    value *= confidence[None, :]
    np.negative(early, out=early)  # due - arrival, exactly
    np.maximum(0.0, early, out=early)
    early *= speed_mps  # slack
    risk = ((1.0 - confidence) * misguide_weight)[None, :] * distance_m
    value -= risk
    early *= slack_weight
    value -= early
    return value
