"""Environment configuration: penalty weights and observation scaling, validated on update."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

__all__ = ["EnvConfig"]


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
    """

    it_penalty: float = 10.0
    energy_penalty: float = 10.0
    distance_penalty: float = 10.0
    rmin_penalty: float = 10.0
    position_scale_m: float = 200.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"config.{f.name}: expected a finite number, got {value!r}")
            object.__setattr__(self, f.name, float(value))
            if f.name == "position_scale_m" and value <= 0:
                raise ValueError(f"config.position_scale_m: must be > 0; got {value}")
            if f.name != "position_scale_m" and value < 0:
                raise ValueError(f"config.{f.name}: must be >= 0; got {value}")

    def replace(self, **changes: Any) -> "EnvConfig":
        """A validated copy with ``changes``; unknown keys are rejected."""
        known = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"config: unknown keys {unknown}; valid keys are {sorted(known)}")
        return dataclasses.replace(self, **changes)
