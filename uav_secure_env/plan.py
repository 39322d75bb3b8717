"""Plans (full open-loop decisions) and their score: the toolkit's one yardstick.

A :class:`Plan` holds, for slots n = 1..N, the 3D positions of U and J, the transmit power of the
scheduled GD, J's jamming power and the scheduled GD (-1 for none). :func:`score_plan` returns the
paper's objective (p01a), its expected-SE variant, each GD's average secrecy SE and every constraint
of P1 with its value, limit and slack. The environment, the solver and every report grade plans
with this function; the environment's per-slot reward is built from the same
:func:`~uav_secure_env.physics.slot_outcome`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import physics
from .scenario import Scenario, ScenarioError, _contains_bool, atomic_write_text, read_json, real_numbers
from .xp import namespace, traced

__all__ = ["Plan", "PlanError", "Constraint", "PlanScore", "score_plan", "propulsion_profile", "tolerance",
           "TOLERANCES"]

PLAN_KEYS = ("u", "j", "p_gd", "p_j", "schedule")
#: the optional key of a plan JSON holding the scenario the plan was made for (Scenario.to_dict)
SCENARIO_KEY = "scenario"

#: Absolute tolerances by kind of constraint; see :func:`tolerance`.
TOLERANCES = {"length": 1e-6, "speed": 1e-6, "propulsion": 1e-9, "power": 1e-12, "interference": 0.0, "rate": 1e-9}


def tolerance(limit: float, kind: str) -> float:
    """Floating-point allowance of a constraint with this ``limit``: ``1e-9 |limit|`` plus an absolute term.

    :func:`score_plan` calls a constraint satisfied within this allowance, and the environment
    charges a penalty exactly when it is exceeded, so "penalty-free" and "feasible" agree. A JAX ``limit`` (the
    compiled search's traced scenario) gives a JAX scalar.
    """
    if not traced(namespace(limit)):
        limit = float(limit)
    return 1e-9 * abs(limit) + TOLERANCES[kind]


class PlanError(ValueError):
    """A malformed plan; the message names the field and what is allowed."""


@dataclass(frozen=True, eq=False)
class Plan:
    """An open-loop decision for slots 1..N (metres, watts).

    Attributes:
        u, j: ``[N, 3]`` positions (x, y, z) of U and J in slot n.
        p_gd: ``[N]`` transmit power of the GD scheduled in slot n (ignored, i.e. zero, when none is).
        p_j: ``[N]`` jamming power of J.
        schedule: ``[N]`` index k of the scheduled GD D_{k+1}, or -1 for none.
    """

    u: np.ndarray
    j: np.ndarray
    p_gd: np.ndarray
    p_j: np.ndarray
    schedule: np.ndarray

    def __post_init__(self) -> None:
        u = _array("u", self.u, 2)
        n = len(u)
        if u.shape != (n, 3) or n < 2:
            raise PlanError(f"plan.u: expected shape [N >= 2, 3], got {list(u.shape)}")
        arrays = {"u": u, "j": _array("j", self.j, 2), "p_gd": _array("p_gd", self.p_gd, 1),
                  "p_j": _array("p_j", self.p_j, 1)}
        for name, shape in (("j", (n, 3)), ("p_gd", (n,)), ("p_j", (n,))):
            if arrays[name].shape != shape:
                raise PlanError(f"plan.{name}: expected shape {list(shape)} (N = {n} from plan.u), "
                                f"got {list(arrays[name].shape)}")
        for name in ("p_gd", "p_j"):
            if np.any(arrays[name] < 0.0):
                slot = int(np.argmax(arrays[name] < 0.0))
                raise PlanError(f"plan.{name}: powers must be >= 0 W, got {arrays[name][slot]} in slot {slot + 1}")
        try:
            if _contains_bool(self.schedule):
                raise TypeError
            sched = np.asarray(self.schedule)
        except (TypeError, ValueError, OverflowError):
            raise PlanError("plan.schedule: expected a 1-D array of integers (a GD index, or -1 for none)") from None
        if sched.shape != (n,):
            raise PlanError(f"plan.schedule: expected shape [{n}], got {list(sched.shape)}")
        if sched.dtype.kind not in "iuf" or (sched.dtype.kind == "f" and not (
                np.all(np.isfinite(sched)) and np.all(sched == np.round(sched)))):
            raise PlanError("plan.schedule: expected integers (a GD index, or -1 for none)")
        if np.any(sched < -1) or np.any(sched > _MAX_INDEX):
            bad = sched[(sched < -1) | (sched > _MAX_INDEX)][0]
            raise PlanError(f"plan.schedule: values must be >= -1 (a GD index, or -1 for none), got {bad}"
                            if bad < -1 else f"plan.schedule: values must be GD indices (< 2^31), got {bad}")
        arrays["schedule"] = sched.astype(np.int64)
        for name, arr in arrays.items():
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def n_slots(self) -> int:
        return len(self.u)

    def check_against(self, scenario: Scenario) -> None:
        """Raise :class:`PlanError` unless the plan has the scenario's N slots and GD indices."""
        if self.n_slots != scenario.n_slots:
            raise PlanError(f"plan: has {self.n_slots} slots, the scenario has N = {scenario.n_slots}")
        if np.any(self.schedule >= scenario.n_gds):
            raise PlanError(f"plan.schedule: values must be in [-1, {scenario.n_gds - 1}] for K = "
                            f"{scenario.n_gds} GDs, got {int(self.schedule.max())}")

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        return {"u": self.u.tolist(), "j": self.j.tolist(), "p_gd": self.p_gd.tolist(), "p_j": self.p_j.tolist(),
                "schedule": self.schedule.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Plan":
        if not isinstance(data, dict):
            raise PlanError(f"plan: expected a JSON object with keys {list(PLAN_KEYS)}, got {type(data).__name__}")
        missing = [k for k in PLAN_KEYS if k not in data]
        extra = sorted(set(data) - set(PLAN_KEYS) - {SCENARIO_KEY})
        if missing or extra:
            raise PlanError(f"plan: expected the keys {list(PLAN_KEYS)} (and optionally {SCENARIO_KEY!r}); missing "
                            f"{missing}, unknown {extra}")
        return cls(**{k: data[k] for k in PLAN_KEYS})

    def save(self, path: str | os.PathLike, scenario: Scenario | None = None) -> None:
        """Write the plan JSON atomically, with the ``scenario`` it was made for under ``"scenario"`` if given
        (``evaluate.py score`` then scores it on that scenario)."""
        data = self.to_dict()
        if scenario is not None:
            self.check_against(scenario)
            data[SCENARIO_KEY] = scenario.to_dict()
        atomic_write_text(path, json.dumps(data) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Plan":
        """Read a plan JSON; a bad file raises :class:`PlanError` with the path and the field."""
        return cls.load_with_scenario(path)[0]

    @classmethod
    def load_with_scenario(cls, path: str | os.PathLike) -> tuple["Plan", Scenario | None]:
        """Read a plan JSON and the scenario saved with it (None for a plan file without one)."""
        data = read_json(path, "plan", PlanError)
        try:
            plan = cls.from_dict(data)
            scenario = None if SCENARIO_KEY not in data else Scenario.from_dict(data[SCENARIO_KEY])
            if scenario is not None:
                plan.check_against(scenario)
        except (PlanError, ScenarioError) as exc:
            raise PlanError(f"plan file {path}: {exc}") from None
        return plan, scenario

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Plan) and all(np.array_equal(getattr(self, k), getattr(other, k)) for k in PLAN_KEYS)

    __hash__ = None  # mutable-looking container of arrays; compare with ==


#: Largest |value| of a plan entry (metres or watts); beyond it the physics overflows to inf.
MAX_ABS_VALUE = 1e12
_MAX_INDEX = 2**31 - 1


def _array(name: str, value, ndim: int) -> np.ndarray:
    try:  # numbers only (real_numbers: no booleans, strings or objects), as for schedule; copied, then frozen
        arr = np.array(real_numbers(value, f"plan.{name}"), dtype=float)
    except ValueError:
        raise PlanError(f"plan.{name}: expected a {ndim}-D array of numbers") from None
    if arr.ndim != ndim:
        raise PlanError(f"plan.{name}: expected a {ndim}-D array, got {arr.ndim}-D")
    if not np.all(np.isfinite(arr)):
        raise PlanError(f"plan.{name}: values must be finite (no NaN or inf)")
    if arr.size and np.max(np.abs(arr)) > MAX_ABS_VALUE:
        raise PlanError(f"plan.{name}: values must be within +-{MAX_ABS_VALUE:.0e}, got {np.max(np.abs(arr)):.6g}")
    return arr


#: the unit of a constraint's value and limit, by the kind of quantity it bounds
CONSTRAINT_UNITS = {"speed": "m/s", "length": "m", "propulsion": "W", "power": "W", "interference": "W",
                    "rate": "bps/Hz"}


@dataclass(frozen=True)
class Constraint:
    """One constraint of P1 evaluated on a plan: ``value <= limit`` or ``value >= limit``.

    ``slack`` is ``limit - value`` for ``<=`` and ``value - limit`` for ``>=``; it is negative when
    violated. ``satisfied`` allows ``tolerance`` (floating-point rounding). ``unit`` is that of value and
    limit (a propulsion constraint's value is the average power over the flight, in W).
    """

    name: str
    equation: str
    sense: str
    value: float
    limit: float
    tolerance: float
    unit: str = ""

    @property
    def slack(self) -> float:
        return self.limit - self.value if self.sense == "<=" else self.value - self.limit

    @property
    def satisfied(self) -> bool:
        return self.slack >= -self.tolerance

    @property
    def excess(self) -> float:
        """How far the value is past the limit (0 where it is within), in ``unit``."""
        return max(0.0, -self.slack)

    @property
    def excess_fraction(self) -> float | None:
        """``excess`` as a fraction of the limit (None for a limit of 0, such as the start and end points)."""
        return self.excess / abs(self.limit) if self.limit != 0.0 else None

    def to_dict(self) -> dict[str, Any]:
        return {"equation": self.equation, "sense": self.sense, "value": self.value, "limit": self.limit,
                "unit": self.unit, "slack": self.slack, "satisfied": self.satisfied}


def propulsion_profile(scenario: Scenario, positions: np.ndarray, uav: str) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal and vertical propulsion power ``[N - 1]`` over each flight interval (speedxy, speedz)."""
    return propulsion_profile_of(positions, scenario.slot_s, scenario.rotor(uav), scenario.weight(uav))


def propulsion_profile_of(positions, slot_s: float, rotor: dict, weight: float) -> tuple:
    """:func:`propulsion_profile` on the slot length, the rotor's keyword arguments (``Scenario.rotor``) and the
    weight: numpy, or JAX for JAX arrays (the compiled search, :mod:`uav_secure_env.compiled_search.plans`)."""
    xp = namespace(positions)
    step = xp.diff(xp.asarray(positions, dtype=float), axis=0) / slot_s
    hor = physics.propulsion_power_horizontal(xp.hypot(step[:, 0], step[:, 1]), **rotor)
    ver = physics.propulsion_power_vertical(step[:, 2], weight=weight)
    return hor, ver


@dataclass(frozen=True)
class PlanScore:
    """Score of a plan: the objective, per-GD and per-slot values, and every constraint of P1."""

    asse: float
    asse_exact: float
    gd_sse: np.ndarray
    gd_sse_exact: np.ndarray
    slots: dict[str, np.ndarray]
    constraints: dict[str, Constraint] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return all(c.satisfied for c in self.constraints.values())

    @property
    def violations(self) -> dict[str, float]:
        """Constraint name -> amount of violation (positive), for the violated ones only."""
        return {n: -c.slack for n, c in self.constraints.items() if not c.satisfied}

    def to_dict(self) -> dict[str, Any]:
        return {"asse": self.asse, "asse_exact": self.asse_exact, "feasible": self.feasible,
                "gd_sse": self.gd_sse.tolist(), "gd_sse_exact": self.gd_sse_exact.tolist(),
                "constraints": {n: c.to_dict() for n, c in self.constraints.items()},
                "violations": self.violations, "slots": {k: v.tolist() for k, v in self.slots.items()}}


def score_plan(scenario: Scenario, plan: Plan) -> PlanScore:
    """The ASSE of a plan (p01a) and its expected-SE variant, per-GD SSE and all constraints of P1.

    ``asse`` averages the paper's secrecy-SE lower bound (keda1 with the r_E bounds) of the
    scheduled GD over the N slots; ``asse_exact`` uses the full PLoS expected SE at U
    (expectedRkU) instead of the LoS-only bound. Constraints are reported, not enforced: an
    infeasible plan still gets its objective, with ``feasible`` False and its ``violations``.
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    if not isinstance(plan, Plan):
        raise ValueError(f"plan: expected a Plan (Plan.from_dict or Plan.load for JSON), got {type(plan).__name__}")
    plan.check_against(scenario)
    s = scenario
    n = s.n_slots
    e_hat = s.e_track
    out = physics.slot_outcome(s, plan.u, plan.j, e_hat, plan.p_gd, plan.p_j, plan.schedule)
    active = plan.schedule >= 0
    p_gd = np.where(active, plan.p_gd, 0.0)
    onehot = (plan.schedule[:, None] == np.arange(s.n_gds)[None, :])
    gd_sse = (onehot * out.sse[:, None]).sum(axis=0) / n
    gd_sse_exact = (onehot * out.sse_exact[:, None]).sum(axis=0) / n
    slots = {"sse": out.sse, "sse_exact": out.sse_exact, "rate_u": out.rate_u, "rate_u_expected": out.rate_u_expected,
             "rate_e": out.rate_e, "interference_w": out.interference}
    c: dict[str, Constraint] = {}

    def add(name, eq, sense, value, limit, kind):
        c[name] = Constraint(name, eq, sense, float(value), float(limit), tolerance(limit, kind),
                             CONSTRAINT_UNITS[kind])

    for uav, pos in (("u", plan.u), ("j", plan.j)):
        step = np.diff(pos, axis=0)
        hor, ver = propulsion_profile(s, pos, uav)
        slots[f"p_hor_{uav}_w"], slots[f"p_ver_{uav}_w"] = hor, ver
        start, end = s.endpoints(uav)
        hor_budget, ver_budget = s.budgets(uav)
        add(f"speed_xy_{uav}", "p01k", "<=", np.hypot(step[:, 0], step[:, 1]).max() / s.slot_s, s.v_xy_max_mps, "speed")
        add(f"speed_z_{uav}", "p01m", "<=", np.abs(step[:, 2]).max() / s.slot_s, s.v_z_max_mps, "speed")
        add(f"altitude_min_{uav}", "p01p", ">=", pos[:, 2].min(), s.h_min_m, "length")
        add(f"altitude_max_{uav}", "p01p", "<=", pos[:, 2].max(), s.h_max_m, "length")
        add(f"start_{uav}", "p01n, p01o", "<=", np.linalg.norm(pos[0] - start), 0.0, "length")
        add(f"end_{uav}", "p01n, p01o", "<=", np.linalg.norm(pos[-1] - end), 0.0, "length")
        add(f"propulsion_hor_{uav}", "p01d", "<=", hor.mean(), hor_budget, "propulsion")
        add(f"propulsion_ver_{uav}", "p01e", "<=", ver.mean(), ver_budget, "propulsion")
    for a, b, pa, pb in (("u", "j", plan.u, plan.j), ("u", "e", plan.u, e_hat), ("j", "e", plan.j, e_hat)):
        add(f"distance_{a}_{b}", "p01q", ">=", np.linalg.norm(pa - pb, axis=1).min(), s.d_min_m, "length")
    add("gd_power_avg", "p01b", "<=", p_gd.mean(), s.p_gd_avg_w, "power")
    add("gd_power_max", "p01c", "<=", p_gd.max(), s.p_gd_max_w, "power")
    add("gd_power_min", "p01c", ">=", p_gd.min(), 0.0, "power")
    add("jam_power_avg", "p01f", "<=", plan.p_j.mean(), s.p_j_avg_w, "power")
    add("jam_power_max", "p01g", "<=", plan.p_j.max(), s.p_j_max_w, "power")
    add("jam_power_min", "p01g", ">=", plan.p_j.min(), 0.0, "power")
    add("interference", "IT", "<=", out.interference.max(), s.gamma_w, "interference")
    add("r_min", "p01r", ">=", gd_sse.min(), s.r_min_bps_hz, "rate")
    return PlanScore(asse=float(out.sse.mean()), asse_exact=float(out.sse_exact.mean()), gd_sse=gd_sse,
                     gd_sse_exact=gd_sse_exact, slots=slots, constraints=c)
