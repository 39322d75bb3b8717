"""Environment configuration: penalty weights and observation scaling, validated on update."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal, get_args

import numpy as np

__all__ = ["EnvConfig", "GD_ORDERS", "GdOrder", "ResidualBase", "gd_order"]

#: The type of ``EnvConfig.gd_order`` and its values.
GdOrder = Literal["scenario", "x"]
GD_ORDERS = get_args(GdOrder)
#: The type of ``EnvConfig.residual_to``: ``"none"`` or the name of a residual base of the baseline registry
#: (:func:`uav_secure_env.baselines.residual_bases`: ``tour``, ``tour-climb`` and any registered since).
ResidualBase = str
_CHOICES = {"gd_order": lambda: GD_ORDERS, "residual_to": lambda: ("none",) + _residual_bases()}


def _residual_bases() -> tuple[str, ...]:
    from .baselines import residual_bases

    return residual_bases()


def gd_order(gd_xy, order: str) -> list[int]:
    """The scenario indices of the GDs in the order the observation lists them (``EnvConfig.gd_order``)."""
    k = len(gd_xy)
    if order == "scenario":
        return list(range(k))
    return sorted(range(k), key=lambda i: (float(gd_xy[i][0]), float(gd_xy[i][1]), i))


#: The smallest ``EnvConfig.position_scale_m``: positions of up to 1e6 m over it stay far inside float32.
MIN_POSITION_SCALE_M = 1e-3

@dataclass(frozen=True)
class EnvConfig:
    """Settings of :class:`~uav_secure_env.env.DualUAVSecureEnv` (the physics lives in the Scenario).

    Every penalty is in bps/Hz of ASSE, the unit of the return, so a weight says how much ASSE one
    unit of violation costs. The defaults (10) make any violation that the physics could reward
    (more power, more energy, a closer pass) cost far more than it earns: one extra bit per slot is
    worth 1/N = 0.025 of return at N = 40.

    Attributes:
        it_penalty: weight of the mean relative excess of the interference at P over Gamma,
            ``it_penalty * max(0, I[n]/Gamma - 1) / N`` per slot (IT).
        energy_penalty: weight of a propulsion-budget overrun; over an episode it charges
            ``energy_penalty * excess / ((N - 1) * max(budget, 1 W))`` for each of the four budgets
            (p01d, p01e), paid in the step in which the overrun grows.
        distance_penalty: weight of a minimum-distance breach, ``distance_penalty * (1 - d/D_min) / N``
            per slot and per pair of U, J and E's estimate that is closer than D_min (p01q).
        rmin_penalty: weight of an R_min shortfall, ``rmin_penalty * sum_k max(0, 1 - SSE_k / R_min)``,
            charged in the last step (p01r).
        position_scale_m: length that normalises positions in the observation.
        enforce_budgets: also hold the four propulsion budgets (p01d, p01e) and the interference
            limit at P (IT) by projection, as the average powers always are
            (:mod:`uav_secure_env.budgets`): a move is shortened where it would leave too little energy
            to reach q^F, and both transmit powers are scaled down where they would exceed Gamma. Their
            penalties then only fire where a scenario's budgets admit no flight at all. Off by default:
            the benchmark's constraints are penalties, and the paper-scenario agents learnt them so.
        gd_order: the order in which the observation lists the GDs (``u_to_gd``, ``rmin_progress``) and
            the action scores them: ``"scenario"`` (as numbered in the scenario) or ``"x"`` (by ascending
            x, U's direction of flight from q_U^I to q_U^F, ties by y). With ``"x"`` a policy's inputs
            do not depend on how a layout's GDs happen to be numbered, which a policy for many layouts
            would otherwise have to learn for each of the K! numberings. Plans always use the
            scenario's numbering.
        residual_to: ``"none"`` or a residual base of the baseline registry (:mod:`uav_secure_env.baselines`:
            ``"tour"``, ``"tour-climb"``): the action is a correction to that heuristic's plan, e.g. the loitering GD
            tour heuristic (:func:`~uav_secure_env.policies.tour_plan`, built at every reset in
            milliseconds; ``"tour-climb"`` with U's altitude from
            :func:`~uav_secure_env.policies.climb_altitudes`), residual policy learning. The velocities
            fly towards the heuristic plan's next positions (closed loop, from where the UAVs are) plus
            ``V * a``; the powers are the heuristic's plus ``P^max a / 2``; its scheduled GD gets +0.5
            and the others -0.5 added to the scores ``a``, which can overrule it. All zeros replay the
            heuristic exactly. Fixed when the environment is made (like ``position_scale_m``).
        observe_scenario: add the scenario's numbers to the observation (issue #24's policy over scenarios that
            differ in more than geometry): ``gd_present`` (1 for each GD, 0 for a padded one in the compiled
            environment's ``k_max``) and ``scenario``, the numbers :data:`uav_secure_env.core.SCENARIO_FEATURES`
            names (Gamma, the four budgets, T, P_K^ave, P_J^ave, R_min, r_E), each mapped so that the wide
            distribution's range is [-1, 1]. Fixed when the environment is made.
    """

    it_penalty: float = 10.0
    energy_penalty: float = 10.0
    distance_penalty: float = 10.0
    rmin_penalty: float = 10.0
    position_scale_m: float = 200.0
    enforce_budgets: bool = False
    gd_order: GdOrder = "scenario"
    residual_to: ResidualBase = "none"
    observe_scenario: bool = False

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in _CHOICES:
                choices = _CHOICES[f.name]()
                if value not in choices:
                    raise ValueError(f"config.{f.name}: must be one of {list(choices)}, got {value!r}")
                continue
            if f.type in ("bool", bool):
                if not isinstance(value, (bool, np.bool_)):
                    raise ValueError(f"config.{f.name}: expected true or false, got {value!r}")
                object.__setattr__(self, f.name, bool(value))
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"config.{f.name}: expected a finite number, got {value!r}")
            object.__setattr__(self, f.name, float(value))
            if f.name == "position_scale_m" and value < MIN_POSITION_SCALE_M:
                raise ValueError(f"config.position_scale_m: must be >= {MIN_POSITION_SCALE_M:g} m (smaller scales "
                                 f"overflow the float32 observation); got {value}")
            if f.name != "position_scale_m" and value < 0:
                raise ValueError(f"config.{f.name}: must be >= 0; got {value}")

    def replace(self, **changes: Any) -> "EnvConfig":
        """A validated copy with ``changes``; unknown keys are rejected."""
        known = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"config: unknown keys {unknown}; valid keys are {sorted(known)}")
        return dataclasses.replace(self, **changes)
