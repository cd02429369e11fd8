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

    The arguments broadcast: a (robots, slots) table against per-slot vectors, or one value per
    (robot, slot) pair in flat arrays of equal length.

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
    early = np.subtract(arrival_s, due_s)  # arrival - due
    value = np.maximum(0.0, early)
    value *= speed_mps  # late
    np.subtract(station_m - residual_m, value, out=value)
    np.maximum(0.0, value, out=value)
    value *= confidence
    np.negative(early, out=early)  # due - arrival, exactly
    np.maximum(0.0, early, out=early)
    early *= speed_mps  # slack
    risk = ((1.0 - confidence) * misguide_weight) * distance_m
    value -= risk
    early *= slack_weight
    value -= early
    return value


def saving_reach_m(
    due_s: np.ndarray,
    now_s: float,
    speed_mps: float,
    station_m: np.ndarray,
    residual_m: np.ndarray,
    confidence: np.ndarray,
    misguide_weight: float,
    slack_weight: float,
    travel_weight: float,
    tolerance_m: np.ndarray | float,
) -> np.ndarray:
    """The distance from which a robot cannot save anything on each slot. # (slots,)

    Hybrid-KM sends a robot only where ``g(d) = saving(d) - t_w * (d - D_S) > 0``
    (:func:`expected_saving`; ``d`` the robot's distance to the slot's node). Per slot ``g`` is a
    function of ``d`` alone: with ``E = (due - now) * speed`` a robot at ``d < E`` is early by
    ``E - d`` and on ``[0, E)`` ``g`` is linear; from ``E`` on it is late by ``d - E`` and
    ``g(d) = max(h1, h2)`` with ``h1 = q * (c + E - d) - B * d + K``, ``h2 = -B * d + K`` (``c =
    D_S - rho``, ``B = (1 - q) * kappa + t_w``, ``K = t_w * D_S``), both non-increasing. So
    ``g > 0`` only below the larger of the two roots (when it lies beyond ``E``), or below ``E``
    where the early piece is positive somewhere. The pairs from the reach on need not be
    computed: they are forbidden.

    ``tolerance_m`` is added to ``K``: the reach is that of ``g > -tolerance``, so a pair whose
    computed saving could round above 0 is never left out (choose it far above the rounding
    error of the saving, e.g. 1e-9 times the magnitudes involved).

    Args:
        due_s: Each slot's due time. # (slots,)
        now_s: Now.
        speed_mps: Robot speed.
        station_m: ``D_S`` of each slot's sector. # (slots,)
        residual_m: ``rho`` of each slot. # (slots,)
        confidence: ``q`` of each slot. # (slots,)
        misguide_weight: ``kappa`` (>= 0).
        slack_weight: ``tau`` (>= 0).
        travel_weight: ``t_w`` (>= 0).
        tolerance_m: Slack on ``g`` (> 0). # (slots,) or scalar
    Returns:
        ``inf`` for a slot that any distance may serve, ``-inf`` for one none may.
    """
    q = confidence
    c = station_m - residual_m
    early = (due_s - now_s) * speed_mps  # E
    per_metre = (1.0 - q) * misguide_weight + travel_weight  # B
    constant = travel_weight * station_m + tolerance_m  # K (> 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # inf: no reach
        # Late side (d >= E): the roots of h1 and h2; a zero slope with K > 0 never crosses.
        late_root = np.where(
            q + per_metre > 0, (q * (c + early) + constant) / (q + per_metre), np.inf
        )
        flat_root = np.where(per_metre > 0, constant / per_metre, np.inf)
        reach = np.maximum(late_root, flat_root)
        reach = np.where(reach > np.maximum(early, 0.0), reach, -np.inf)  # none on the late side
        # Early side (d < E): g = a0 + s * d.
        a0 = q * np.maximum(0.0, c) + constant - slack_weight * early
        s = slack_weight - per_metre
        positive_somewhere = np.where(s > 0, a0 + s * early > 0, a0 > 0)
        early_end = np.where(s < 0, np.minimum(early, a0 / -s), early)
    early_end = np.where(positive_somewhere & (early > 0), early_end, -np.inf)
    return np.maximum(reach, early_end)
