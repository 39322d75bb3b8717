"""The benchmark's scenario distribution: seeded draws of the GD layout, E's track and P's position."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field

import numpy as np

from .scenario import Scenario, ScenarioError

__all__ = ["ScenarioRandomizer", "fingerprint"]


def fingerprint(scenario: Scenario) -> str:
    """A short hash of the parts a randomizer draws (GDs, P and E's track, rounded to 1 mm)."""
    parts = [scenario.gd_xy_m, scenario.pu_xy_m, scenario.e_start_m, scenario.e_end_m]
    text = json.dumps([np.round(np.asarray(p, dtype=float), 3).tolist() for p in parts])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class ScenarioRandomizer:
    """Draws scenarios around a base scenario; every draw comes from the generator it is given.

    ``ScenarioRandomizer()`` with its defaults, applied to ``Scenario.paper_default()``, is the
    distribution the benchmark is about (the ``test`` and ``val`` suites are its draws). What varies:

    * **GDs**: K = 4 (the base's K), each uniform in x in [-170, 170] m and y in [-80, 80] m,
      independently, at least 40 m apart. The paper's layout spans x from -150 to 160 m and y from
      -60 to 60 m; the rectangle holds it with 10-20 m to spare on every side.
    * **P**: 10-30 m from one GD chosen uniformly, at a uniform bearing. The paper puts P close to
      D1 (10 m in the default). At 10 m Gamma already caps that GD's power at about 32 mW (below
      P_K^ave's 50 mW), and the cap falls with the cube of the distance.
    * **E's estimated track**: a straight line at the base's 85 m that crosses the area, from a
      uniform point of the circle of radius 290 m around the origin to the opposite side turned by
      up to +-45 degrees (the paper's track runs from (-250, 150) to (250, -150), 291.5 m from the
      origin at each end). A track passing within r_E of a GD is redrawn.

    Everything else is the base's: U's and J's start and end points, Table III's budgets, powers,
    channel and Gamma. Why these ranges: U flies from (-200, 0) to (200, 0) m in 39 s; its 175 W
    average horizontal budget buys a path of about 770 m at the budget's constant speed (J's 130 W
    about 500 m, so J can barely leave its line). GDs spread over the whole 400 m x 400 m square (the
    randomiser's earlier default) put many layouts out of reach (4 of 6 draws had no feasible
    start). Within this rectangle BCD found a feasible plan for 200 of 200 draws
    (``benchmarks/distribution_bench.py``), while the layouts still differ in every GD's side of U's
    path, their order along it, P's GD and E's crossing.

    Attributes:
        gd_x_half_m, gd_y_half_m: each GD is uniform in the rectangle [-gd_x_half_m, gd_x_half_m] x
            [-gd_y_half_m, gd_y_half_m], independently of the others.
        gd_min_separation_m: minimum distance between two GDs (the layout is redrawn until it holds).
        e_track_radius_m: E's estimated track runs from a uniform angle on this circle to the
            opposite side, turned by up to +-45 degrees (the default track spans 291.5 m each side).
        pu_min_offset_m, pu_max_offset_m: P is placed at a uniform distance in this range and a
            uniform bearing from a uniformly chosen GD, as the paper places P near D1.
        randomize_gds, randomize_e_track, randomize_pu: which parts to draw; the others come from
            the base scenario.
        max_tries: draws rejected by the scenario's validation (for instance a track passing
            within r_E of a GD) are redrawn up to this many times.
        exclude: fingerprints (:func:`fingerprint`) of scenarios never to return: a draw that
            coincides with one is redrawn. ``train.py --randomize`` passes the held-out ``test``
            suite's (``uav_secure_env.suites.held_out_fingerprints``).
    """

    gd_x_half_m: float = 170.0
    gd_y_half_m: float = 80.0
    gd_min_separation_m: float = 40.0
    e_track_radius_m: float = 290.0
    pu_min_offset_m: float = 10.0
    pu_max_offset_m: float = 30.0
    randomize_gds: bool = True
    randomize_e_track: bool = True
    randomize_pu: bool = True
    max_tries: int = 100
    exclude: frozenset[str] = field(default_factory=frozenset, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.exclude, (frozenset, set)) or not all(isinstance(f, str) for f in self.exclude):
            raise ValueError("randomizer.exclude: must be a set of scenario fingerprints (strings)")
        object.__setattr__(self, "exclude", frozenset(self.exclude))
        for name in ("gd_x_half_m", "gd_y_half_m", "e_track_radius_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"randomizer.{name}: must be > 0; got {getattr(self, name)}")
        if self.gd_min_separation_m < 0:
            raise ValueError(f"randomizer.gd_min_separation_m: must be >= 0; got {self.gd_min_separation_m}")
        if not self.pu_min_offset_m > 0:
            raise ValueError(f"randomizer.pu_min_offset_m: must be > 0; got {self.pu_min_offset_m}")
        if not self.pu_max_offset_m >= self.pu_min_offset_m:
            raise ValueError(f"randomizer.pu_max_offset_m: must be >= pu_min_offset_m ({self.pu_min_offset_m}); "
                             f"got {self.pu_max_offset_m}")
        if self.max_tries < 1:
            raise ValueError(f"randomizer.max_tries: must be >= 1; got {self.max_tries}")

    def max_abs_coordinate_m(self, base: Scenario) -> float:
        """Largest |x| or |y| of any GD, P, endpoint or track point a draw can produce."""
        fixed = [abs(c) for name in ("u_start_m", "u_end_m", "j_start_m", "j_end_m") for c in getattr(base, name)[:2]]
        fixed += [float(np.abs(base.gd_xy).max()), float(np.abs(base.pu_xy).max())]
        fixed += [abs(c) for name in ("e_start_m", "e_end_m") for c in getattr(base, name)[:2]]
        return max(fixed + [max(self.gd_x_half_m, self.gd_y_half_m) + self.pu_max_offset_m, self.e_track_radius_m])

    def sample(self, base: Scenario, rng: np.random.Generator) -> Scenario:
        """A valid scenario drawn with ``rng``; raises ScenarioError after ``max_tries`` rejections."""
        if not isinstance(base, Scenario):
            raise ValueError(f"base: expected a Scenario, got {type(base).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng: expected a numpy.random.Generator (np.random.default_rng(seed)), got "
                             f"{type(rng).__name__}")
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
                dist = rng.uniform(self.pu_min_offset_m, self.pu_max_offset_m)
                changes["pu_xy_m"] = (anchor[0] + dist * math.cos(angle), anchor[1] + dist * math.sin(angle))
            try:
                drawn = base.replace(**changes)
            except ScenarioError as exc:
                last = exc
                continue
            if self.exclude and fingerprint(drawn) in self.exclude:
                last = ScenarioError("the draw is an excluded (held-out) scenario")
                continue
            return drawn
        raise ScenarioError(f"randomizer: no valid scenario in {self.max_tries} draws; last error: {last}")

    def _draw_gds(self, k: int, rng: np.random.Generator) -> np.ndarray:
        for _ in range(1000):
            gd = rng.uniform(-1.0, 1.0, size=(k, 2)) * (self.gd_x_half_m, self.gd_y_half_m)
            d = np.hypot(*(gd[:, None, :] - gd[None, :, :]).transpose(2, 0, 1))
            if k == 1 or d[np.triu_indices(k, 1)].min() >= self.gd_min_separation_m:
                return gd
        raise ScenarioError(f"randomizer.gd_min_separation_m: cannot place {k} GDs "
                            f"{self.gd_min_separation_m} m apart in the rectangle")
