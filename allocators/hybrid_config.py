"""Hybrid-KM's weights and rules, in a frozen dataclass validated when built."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from warehouse_env.sim.matching import EXACT_TIES_UP_TO


@dataclass(frozen=True)
class HybridKMConfig:
    """Weights and rules of Hybrid-KM (:mod:`allocators.hybrid_km` says what each does).

    Attributes:
        alpha: Weight of the uncertainty term ``u`` (slots only).
        beta: Weight of the normalised distance (and of the saving, for slots).
        sigma: Weight of the sector completion rate ``eta_S``.
        mu: Mix of confidence and entropy score in ``u``.
        horizon_frames: Forecast horizon, frames: how far ahead slots are placed.
        hold_s: How long a pre-positioned robot is held (renewed at each round while it keeps a
            slot); None = the forecast horizon, released when a round does not support it (v0).
        sector_lock: Held robots may only take real tasks of their sector (v0).
        slot_timing: Place slots at their expected time (False: all due now, v0).
        placement: ``"anchors"`` (greedy p-median of past pickups) or ``"centre"`` (v0).
        anchors_per_sector: Anchor nodes per sector.
        saving_gate: Send a robot only when its expected saving is positive (False: when the
            paper's cost is below ``stay_cost``, v0).
        stay_cost: The v0 gate.
        misguide_weight: ``kappa``: metres of misguided trip counted per metre saved.
        slack_weight: ``tau``: cost per metre-equivalent a robot would arrive early.
        travel_weight: ``t_w``: cost per metre a robot drives farther than one from the stations.
        leave_weight: A held robot taking a real task outside its sector pays this times the
            sector's station distance (normalised).
        hysteresis: Discount of a robot's current choice (normalised distance units).
        real_task_bonus: Subtracted from real-task costs so real tasks are served first.
        age_weight: Metres of detour worth one second of a real task's age.
        rematch: Robots heading to a real task take part in every matching.
        plan_loaded: Loaded robots take part in the slots, from their drop-off once free: a slot
            matched to one is reserved for it (nothing is sent; the next matching plans again),
            so an idle robot far away is not sent ahead where a robot about to be free is
            nearer. (Real tasks go to robots free now, as in null-km.)
        completion_window_s: Window of the completion rate ``eta_S``.
        entropy_frames: Frames of history in the entropy score.
        max_predicted_per_sector: Cap on slots per sector.
        past_frames: Frames of pre-episode history handed to the forecaster in front of the
            episode's frames (one day and some by default: enough for a seasonal model).
        exact_ties_up_to: Candidate robots up to which the matching keeps its stay-column form;
            above, its reduced form, the same optimal cost about twice as fast at 500 robots
            (:func:`~warehouse_env.sim.matching.match_or_stay`; ties may resolve differently).
    """

    alpha: float = 0.1
    beta: float = 1.0
    sigma: float = 0.05
    mu: float = 0.5
    horizon_frames: int = 10
    hold_s: float | None = 600.0
    sector_lock: bool = False
    slot_timing: bool = True
    placement: Literal["anchors", "centre"] = "anchors"
    anchors_per_sector: int = 4
    saving_gate: bool = True
    stay_cost: float = 0.6
    misguide_weight: float = 6.0
    slack_weight: float = 0.2
    travel_weight: float = 0.1
    leave_weight: float = 10.0
    leave_bonus_share: float = 0.0
    hysteresis: float = 0.05
    real_task_bonus: float = 10.0
    age_weight: float = 0.0
    rematch: bool = True
    retarget: bool = True
    plan_loaded: bool = True
    completion_window_s: float = 600.0
    entropy_frames: int = 20
    max_predicted_per_sector: int = 50
    past_frames: int = 3000
    exact_ties_up_to: int = EXACT_TIES_UP_TO

    def __post_init__(self) -> None:
        for name in (
            "alpha",
            "beta",
            "sigma",
            "hysteresis",
            "real_task_bonus",
            "misguide_weight",
            "slack_weight",
            "travel_weight",
            "leave_weight",
            "age_weight",
        ):
            if not 0 <= getattr(self, name) < math.inf:
                raise ValueError(
                    f"HybridKMConfig.{name} must be finite and >= 0; got {getattr(self, name)}"
                )
        if not 0 <= self.mu <= 1:
            raise ValueError(f"HybridKMConfig.mu must lie in [0, 1]; got {self.mu}")
        for name in (
            "horizon_frames",
            "entropy_frames",
            "max_predicted_per_sector",
            "past_frames",
            "anchors_per_sector",
        ):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(f"HybridKMConfig.{name} must be a positive integer")
        if not self.completion_window_s > 0:
            raise ValueError("HybridKMConfig.completion_window_s must be > 0")
        limit = self.exact_ties_up_to
        if isinstance(limit, bool) or not isinstance(limit, int) or limit < 0:
            raise ValueError(
                "HybridKMConfig.exact_ties_up_to must be an integer >= 0; "
                f"got {self.exact_ties_up_to!r}"
            )
        if self.hold_s is not None and not self.hold_s > 0:
            raise ValueError(f"HybridKMConfig.hold_s must be > 0 or None; got {self.hold_s}")
        if self.placement not in ("anchors", "centre"):
            raise ValueError(
                f"HybridKMConfig.placement must be 'anchors' or 'centre'; got {self.placement!r}"
            )
