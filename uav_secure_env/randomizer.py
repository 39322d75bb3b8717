"""A seeded scenario randomiser for generalisation studies (GD layout, E's track, P)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scenario import Scenario, ScenarioError

__all__ = ["ScenarioRandomizer"]


@dataclass(frozen=True)
class ScenarioRandomizer:
    """Draws scenarios around a base scenario; every draw comes from the generator it is given.

    Attributes:
        area_half_m: GDs are uniform in the square [-area_half_m, area_half_m]^2 (the paper's
            400 m x 400 m area by default).
        gd_min_separation_m: minimum distance between two GDs (redrawn until it holds).
        e_track_radius_m: E's estimated track runs from a uniform angle on this circle to the
            opposite side, turned by up to +-45 degrees (the default track spans 291.5 m each side).
        pu_max_offset_m: P is placed within this distance (at least 5 m) of a uniformly chosen GD,
            as the paper places P near D1.
        randomize_gds, randomize_e_track, randomize_pu: which parts to draw; the others come from
            the base scenario.
        max_tries: draws rejected by the scenario's validation (for instance a track passing
            within r_E of a GD) are redrawn up to this many times.
    """

    area_half_m: float = 200.0
    gd_min_separation_m: float = 50.0
    e_track_radius_m: float = 290.0
    pu_max_offset_m: float = 30.0
    randomize_gds: bool = True
    randomize_e_track: bool = True
    randomize_pu: bool = True
    max_tries: int = 100

    def __post_init__(self) -> None:
        for name in ("area_half_m", "e_track_radius_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"randomizer.{name}: must be > 0; got {getattr(self, name)}")
        if self.gd_min_separation_m < 0:
            raise ValueError(f"randomizer.gd_min_separation_m: must be >= 0; got {self.gd_min_separation_m}")
        if not self.pu_max_offset_m >= 5.0:
            raise ValueError(f"randomizer.pu_max_offset_m: must be >= 5; got {self.pu_max_offset_m}")
        if self.max_tries < 1:
            raise ValueError(f"randomizer.max_tries: must be >= 1; got {self.max_tries}")

    def max_abs_coordinate_m(self, base: Scenario) -> float:
        """Largest |x| or |y| of any GD, P, endpoint or track point a draw can produce."""
        fixed = [abs(c) for name in ("u_start_m", "u_end_m", "j_start_m", "j_end_m") for c in getattr(base, name)[:2]]
        fixed += [float(np.abs(base.gd_xy).max()), float(np.abs(base.pu_xy).max())]
        fixed += [abs(c) for name in ("e_start_m", "e_end_m") for c in getattr(base, name)[:2]]
        return max(fixed + [self.area_half_m + self.pu_max_offset_m, self.e_track_radius_m])

    def sample(self, base: Scenario, rng: np.random.Generator) -> Scenario:
        """A valid scenario drawn with ``rng``; raises ScenarioError after ``max_tries`` rejections."""
        last = None
        for _ in range(self.max_tries):
            changes = {}
            gd = base.gd_xy
            if self.randomize_gds:
                gd = self._draw_gds(base.n_gds, rng)
                changes["gd_xy_m"] = gd
            if self.randomize_e_track:
                phi = rng.uniform(0.0, 2.0 * math.pi)
                psi = phi + math.pi + rng.uniform(-math.pi / 4.0, math.pi / 4.0)
                r = self.e_track_radius_m
                changes["e_start_m"] = (r * math.cos(phi), r * math.sin(phi), base.e_start_m[2])
                changes["e_end_m"] = (r * math.cos(psi), r * math.sin(psi), base.e_end_m[2])
            if self.randomize_pu:
                anchor = gd[rng.integers(len(gd))]
                angle = rng.uniform(0.0, 2.0 * math.pi)
                dist = rng.uniform(5.0, self.pu_max_offset_m)
                changes["pu_xy_m"] = (anchor[0] + dist * math.cos(angle), anchor[1] + dist * math.sin(angle))
            try:
                return base.replace(**changes)
            except ScenarioError as exc:
                last = exc
        raise ScenarioError(f"randomizer: no valid scenario in {self.max_tries} draws; last error: {last}")

    def _draw_gds(self, k: int, rng: np.random.Generator) -> np.ndarray:
        for _ in range(1000):
            gd = rng.uniform(-self.area_half_m, self.area_half_m, size=(k, 2))
            d = np.hypot(*(gd[:, None, :] - gd[None, :, :]).transpose(2, 0, 1))
            if k == 1 or d[np.triu_indices(k, 1)].min() >= self.gd_min_separation_m:
                return gd
        raise ScenarioError(f"randomizer.gd_min_separation_m: cannot place {k} GDs "
                            f"{self.gd_min_separation_m} m apart in the area")
