"""The benchmark's scenario distribution: seeded draws of the GD layout, E's track and P's position."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field

import numpy as np

from .scenario import Scenario, ScenarioError

__all__ = ["ScenarioRandomizer", "WIDE", "budget_floor", "fingerprint", "with_duration"]

#: The wide distribution's ranges (issue #24), :meth:`ScenarioRandomizer.wide`'s: each is a field of
#: :class:`ScenarioRandomizer` (see its docstring for what each range does).
WIDE = {"n_gds_range": (2, 8), "gamma_db_range": (-120.0, -90.0), "budget_scale_range": (0.85, 1.15),
        "duration_s_range": (30.0, 50.0), "power_scale_range": (0.5, 2.0), "r_min_range": (0.0, 0.5),
        "r_e_range": (5.0, 15.0)}


def fingerprint(scenario: Scenario) -> str:
    """A short hash of the parts a randomizer draws (GDs, P and E's track, rounded to 1 mm)."""
    parts = [scenario.gd_xy_m, scenario.pu_xy_m, scenario.e_start_m, scenario.e_end_m]
    text = json.dumps([np.round(np.asarray(p, dtype=float), 3).tolist() for p in parts])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


_BUDGETS = ("u_hor_budget_w", "u_ver_budget_w", "j_hor_budget_w", "j_ver_budget_w")
#: A budget above any flight's need, which lets a draw validate before its own budgets are drawn for its T.
_PLACEHOLDER_BUDGET_W = 1e6


def budget_floor(scenario: Scenario, name: str, margin: float) -> float:
    """The least a scaled propulsion budget ``name`` (``u_hor_budget_w``, ...) may be: ``1 + margin`` times the least
    any trajectory of its UAV needs in ``scenario`` (:meth:`Scenario.minimum_budgets`), or 0.1 W where that is 0."""
    uav, axis = name[0], 0 if "_hor_" in name else 1
    least = scenario.minimum_budgets(uav)[axis]
    return least * (1.0 + margin) if least > 0 else 0.1


def _duration_changes(scenario: Scenario, duration_s: float) -> dict[str, float]:
    """The ``Scenario.replace`` changes of mission time ``duration_s`` with N kept: delta_t = T / N."""
    return {"duration_s": duration_s, "slot_s": duration_s / scenario.n_slots}


def with_duration(scenario: Scenario, duration_s: float, margin: float | None = None) -> Scenario:
    """``scenario`` with mission time ``duration_s`` and its N kept (delta_t = T / N), as the wide distribution draws T;
    with ``margin``, each propulsion budget raised to :func:`budget_floor` for that T where it is below (a shorter
    mission needs faster, costlier flight: J's 130 W of Table III is short of the 132.6 W its 400 m in 29.25 s need)."""
    changes = _duration_changes(scenario, duration_s)
    if margin is None:
        return scenario.replace(**changes)
    drawn = scenario.replace(**changes, **{name: _PLACEHOLDER_BUDGET_W for name in _BUDGETS})
    return drawn.replace(**{name: max(getattr(scenario, name), budget_floor(drawn, name, margin)) for name in _BUDGETS})


#: (field, lowest low, highest high, the allowed range in words) of each wide range.
_RANGE_LIMITS = (
    ("n_gds_range", 1, 64, "1 <= low <= high <= 64"),
    ("gamma_db_range", -200.0, 0.0, "-200 <= low <= high <= 0 dB"),
    ("budget_scale_range", 0.0, 10.0, "0 <= low <= high <= 10"),
    ("duration_s_range", 1e-3, 1e6, "0 < low <= high (s)"),
    ("power_scale_range", 1e-6, 1e3, "0 < low <= high"),
    ("r_min_range", 0.0, 1e3, "0 <= low <= high (bps/Hz)"),
    ("r_e_range", 0.0, 1e4, "0 <= low <= high (m)"),
)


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
    channel and Gamma (unless one of the ranges below is set). Why these ranges: U flies from
    (-200, 0) to (200, 0) m in 39 s; its 175 W average horizontal budget buys a path of about 770 m
    at the budget's constant speed (J's 130 W about 500 m, so J can barely leave its line). GDs
    spread over the whole 400 m x 400 m square (the randomiser's earlier default) put many layouts
    out of reach (4 of 6 draws had no feasible start). Within this rectangle BCD found a feasible
    plan for 200 of 200 draws (``benchmarks/distribution_bench.py``), while the layouts still
    differ in every GD's side of U's path, their order along it, P's GD and E's crossing.

    **The wide distribution** (:meth:`wide`, issue #24) also draws what the paper sweeps, each range a field
    below (``None``, the default, keeps the base's value and draws nothing, so the default distribution's
    draws are unchanged):

    | field | range | how |
    |---|---|---|
    | ``n_gds_range`` | K from 2 to 8 | uniform integer, drawn first; the GDs as above |
    | ``gamma_db_range`` | Gamma from -120 to -90 dB | uniform in dB (Fig. 2c sweeps -115 to -95) |
    | ``budget_scale_range`` | each propulsion budget x 0.85 to 1.15 | uniform factor, each on its own, above a floor |
    | ``duration_s_range`` | T from 30 to 50 s | uniform; N stays the base's (40), so delta_t = T / N |
    | ``power_scale_range`` | P_K^ave and P_J^ave x 1/2 to 2 | log-uniform factor, each on its own, at most its peak |
    | ``r_min_range`` | R_min from 0 to 0.5 bps/Hz | uniform |
    | ``r_e_range`` | r_E from 5 to 15 m | uniform; a track within r_E of a GD is redrawn, as above |

    A scaled budget's floor is ``budget_floor_margin`` above the least any trajectory needs for the drawn T
    (:meth:`Scenario.minimum_budgets`): the range's low end is raised to it.

    Why: J's 130 W horizontal budget is 4 W above the least its straight flight needs in 39 s (126 W), so
    J's budget scaled by 0.85 would admit no flight at all; the floor keeps every draw flyable (2 % above
    the least, ``budget_floor_margin``). Mission times from 30 s keep U's straight 400 m at 13.3 m/s, inside
    V_xy; a fixed N keeps the compiled environment's shapes (N is static there) and the policy's horizon.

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
        n_gds_range, gamma_db_range, budget_scale_range, duration_s_range, power_scale_range,
            r_min_range, r_e_range: ``(low, high)`` ranges of the wide distribution (table above), or
            None to keep the base's value.
        budget_floor_margin: a scaled budget is at least ``1 + budget_floor_margin`` times the least
            any trajectory needs (:meth:`Scenario.minimum_budgets`), and at least 0.1 W where that
            least is zero (:func:`budget_floor`).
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
    n_gds_range: tuple[int, int] | None = None
    gamma_db_range: tuple[float, float] | None = None
    budget_scale_range: tuple[float, float] | None = None
    duration_s_range: tuple[float, float] | None = None
    power_scale_range: tuple[float, float] | None = None
    r_min_range: tuple[float, float] | None = None
    r_e_range: tuple[float, float] | None = None
    budget_floor_margin: float = 0.02

    @classmethod
    def wide(cls, **changes) -> "ScenarioRandomizer":
        """The wide distribution (:data:`WIDE`'s ranges over the default layout ranges), with ``changes``."""
        return cls(**{**WIDE, **changes})

    @property
    def is_wide(self) -> bool:
        """Whether any of the wide ranges is set (a draw may then differ from the base in more than geometry)."""
        return any(getattr(self, name) is not None for name in WIDE)

    def n_gds_of(self, base: Scenario) -> tuple[int, ...]:
        """The K a draw can have: ``n_gds_range``'s integers, else the base's K."""
        if self.n_gds_range is None:
            return (base.n_gds,)
        return tuple(range(self.n_gds_range[0], self.n_gds_range[1] + 1))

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
        for name, low_limit, high_limit, allowed in _RANGE_LIMITS:
            value = getattr(self, name)
            if value is None:
                continue
            try:
                low, high = (float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(f"randomizer.{name}: expected (low, high) or None, got {value!r}") from None
            if not (math.isfinite(low) and math.isfinite(high) and low_limit <= low <= high <= high_limit):
                raise ValueError(f"randomizer.{name}: must be (low, high) with {allowed}; got {value!r}")
            if name == "n_gds_range":
                if low != int(low) or high != int(high):
                    raise ValueError(f"randomizer.{name}: must be two integers with {allowed}; got {value!r}")
                low, high = int(low), int(high)
            object.__setattr__(self, name, (low, high))
        if not (math.isfinite(self.budget_floor_margin) and 0.0 <= self.budget_floor_margin <= 0.5):
            raise ValueError(f"randomizer.budget_floor_margin: must be in [0, 0.5]; got {self.budget_floor_margin}")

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
            k = base.n_gds if self.n_gds_range is None else int(rng.integers(self.n_gds_range[0],
                                                                             self.n_gds_range[1] + 1))
            gd = base.gd_xy
            if self.randomize_gds or k != base.n_gds:
                gd = self._draw_gds(k, rng)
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
            if self.is_wide:
                changes.update(self._draw_wide(base, rng))
            if self.budget_scale_range is not None:  # placeholders until the drawn T gives the budgets' floors
                changes.update({name: _PLACEHOLDER_BUDGET_W for name in _BUDGETS})
            try:
                drawn = base.replace(**changes)
                if self.budget_scale_range is not None:
                    drawn = self._scale_budgets(base, drawn, rng)
            except ScenarioError as exc:
                last = exc
                continue
            if self.exclude and fingerprint(drawn) in self.exclude:
                last = ScenarioError("the draw is an excluded (held-out) scenario")
                continue
            return drawn
        raise ScenarioError(f"randomizer: no valid scenario in {self.max_tries} draws; last error: {last}")

    def _draw_wide(self, base: Scenario, rng: np.random.Generator) -> dict:
        """The wide ranges' changes other than the budgets (which depend on the drawn T: :meth:`_scale_budgets`)."""
        changes: dict = {}
        if self.gamma_db_range is not None:
            changes["gamma_db"] = float(rng.uniform(*self.gamma_db_range))
        if self.duration_s_range is not None:
            changes.update(_duration_changes(base, float(rng.uniform(*self.duration_s_range))))
        if self.power_scale_range is not None:
            low, high = (math.log(v) for v in self.power_scale_range)
            for avg, peak in (("p_gd_avg_w", "p_gd_max_w"), ("p_j_avg_w", "p_j_max_w")):
                changes[avg] = min(getattr(base, avg) * math.exp(rng.uniform(low, high)), getattr(base, peak))
        if self.r_min_range is not None:
            changes["r_min_bps_hz"] = float(rng.uniform(*self.r_min_range))
        if self.r_e_range is not None:
            changes["r_e_m"] = float(rng.uniform(*self.r_e_range))
        return changes

    def _scale_budgets(self, base: Scenario, drawn: Scenario, rng: np.random.Generator) -> Scenario:
        """``drawn`` with each of ``base``'s propulsion budgets scaled by a factor of ``budget_scale_range``, never
        below the floor (``budget_floor_margin`` above the least any of its trajectories needs, for its T)."""
        low, high = self.budget_scale_range
        changes = {}
        for name in _BUDGETS:
            floor, value = budget_floor(drawn, name, self.budget_floor_margin), getattr(base, name)
            changes[name] = float(rng.uniform(max(value * low, floor), max(value * high, floor)))
        return drawn.replace(**changes)

    def _draw_gds(self, k: int, rng: np.random.Generator) -> np.ndarray:
        for _ in range(1000):
            gd = rng.uniform(-1.0, 1.0, size=(k, 2)) * (self.gd_x_half_m, self.gd_y_half_m)
            d = np.hypot(*(gd[:, None, :] - gd[None, :, :]).transpose(2, 0, 1))
            if k == 1 or d[np.triu_indices(k, 1)].min() >= self.gd_min_separation_m:
                return gd
        raise ScenarioError(f"randomizer.gd_min_separation_m: cannot place {k} GDs "
                            f"{self.gd_min_separation_m} m apart in the rectangle")
