"""The scenario: every parameter of the system, validated, immutable, in SI units.

``Scenario.paper_default()`` is Table III of the paper. Where the paper leaves a value open, the
default is named here with its reasoning (the ``source`` of each field's metadata, printed by
``python -m uav_secure_env scenario --describe``):

* rotor model of Zeng, Xu and Zhang (IEEE TWC 2019) for both UAVs: P0 = 79.86 W, P1 = 88.63 W,
  U_tip = 120 m/s, v0 = 4.03 m/s, d0 = 0.6, rho = 1.225 kg/m^3, s = 0.05, A = 0.503 m^2 and a
  weight of W = 20 N. Hover then costs P0 + P1 = 168.5 W and the cheapest flight about 126 W near
  10.2 m/s, so Table III's budgets (U 175/65 W, J 130/30 W) are feasible and binding;
* GD positions: the columns of Table III's matrix, x = [-150, -90, 60, 160], y = [50, -60, 60, -50];
* the primary user P sits near D1, as the text says: w_P = (-150, 60) m, with a D_k -> P path-loss
  exponent alpha_P = 3 (ground-to-ground links decay faster than the air links' 2.2) and
  E[h_kP] = rho0 / d_kP^alpha_P; Gamma = -105 dBW = 3.16e-11 W;
* E's estimated position flies a straight line at constant speed from q_E^I to q_E^F over the N
  slots, at 85 m; its true horizontal position lies within r_E of that estimate;
* slots n = 1..N with N = T / delta_t, q[1] = q^I and q[N] = q^F, so there are N - 1 flight
  intervals and the propulsion budgets (p01d, p01e) average over those N - 1 intervals (averaging
  the N - 1 powers over N would quietly give each UAV 1/N more energy; J's margin over the
  cheapest feasible straight flight is only about 4 W);
* the GD power budget (p01b) is one budget shared by all GDs (the equation sums over k);
* descent costs no vertical propulsion power (speedz).

Logarithmic units are converted in :mod:`uav_secure_env.units` only; ``replace`` accepts the
aliases ``gamma_db``, ``noise_power_dbm``, ``rho0_db`` and ``mu_db`` for convenience.

The file format (``schema_version``, :data:`SCHEMA_VERSION`) can grow:

* version 1 (files without ``schema_version``, every file shipped under ``uav_secure_env/suites``): one flat key
  per parameter (:data:`V1_KEYS`), each UAV's rotor constants as ``u_<field>`` / ``j_<field>`` (``u_tip_speed_mps``);
* version 2 (what :meth:`Scenario.save` writes): each UAV's rotor constants as one object ``u_rotor`` / ``j_rotor``
  (the fields of :class:`Rotor`).

:meth:`Scenario.from_dict` reads both. A key missing from a file takes its documented default (the field's
default), and the first file missing a given set of keys says so in one line on the ``uav_secure_env.scenario``
logger (stderr unless logging is configured); an unknown key and a ``schema_version`` newer than this code are
errors. A parameter added with a default therefore leaves every older file loadable, and, since cache keys hash
:meth:`Scenario.canonical_dict` (the version-1 form, plus a later field only where it differs from its default),
leaves every cache key, and so every shipped and cached solver result, as it was.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import logging
import math
import os
import secrets
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from . import physics, units
from .xp import namespace, traced

__all__ = ["Rotor", "Scenario", "ScenarioError", "SCHEMA_VERSION", "V1_KEYS", "paper_default", "atomic_write_text",
           "atomic_write_bytes", "fsync_dir", "read_json", "read_text", "constant_speed_track", "MAX_FILE_BYTES",
           "MAX_GDS", "MAX_SLOTS", "MAX_LENGTH_M"]


class ScenarioError(ValueError):
    """An impossible or malformed scenario; the message names the field and the allowed range."""


#: Largest interference limit Gamma (W): 30 dBW, orders of magnitude above what the GDs' and J's powers cause at P
#: (the paper's is -105 dBW); beyond it a limit changes no plan and only overflows ratios to Gamma.
MAX_GAMMA_W = 1e3

#: Most slots a scenario may have (N = T / delta_t); the environment ends every episode itself after its N slots.
MAX_SLOTS = 100_000
#: Most ground devices a scenario may have. The paper has K = 4 and sweeps no further than 8; an environment step,
#: a plan and the solver's scheduling block all grow with K (the solver's as K * N), and K = 100,000 made a
#: straight-line demo and a solve run for minutes before printing anything.
MAX_GDS = 64
#: Largest input file (JSON, YAML, CSV) a command reads: far above any the project writes, far below what would
#: exhaust a machine's memory when parsed.
MAX_FILE_BYTES = 256 * 2**20
#: Largest |coordinate|, altitude, distance or reach in metres (observations are float32).
MAX_LENGTH_M = 1e9


#: The scenario file format :meth:`Scenario.to_dict` writes (see the module docstring).
SCHEMA_VERSION = 2


def _f(default, unit: str, doc: str, source: str = "Table III"):
    return field(default=default, metadata={"unit": unit, "doc": doc, "source": source})


_ZENG = "Zeng, Xu, Zhang, IEEE TWC 2019 (rotary-wing example); the paper cites this model without values"
_XY3 = "x, y, z in m"


def _as_float(name: str, value) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ScenarioError(f"scenario.{name}: expected a number, got {_short(value)}")
    try:
        value = float(value)
    except OverflowError:
        raise ScenarioError(f"scenario.{name}: must be a finite number, got an integer of {len(str(value))} "
                            "digits") from None
    if not math.isfinite(value):
        raise ScenarioError(f"scenario.{name}: must be finite, got {value}")
    return value


def _short(value, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def _require(ok: bool, name: str, allowed: str, got) -> None:
    if not ok:
        raise ScenarioError(f"scenario.{name}: must be {allowed}; got {got}")


def _rotor_value(name: str, value) -> float:
    """A rotor constant: a finite number > 0 (the error names it ``name``)."""
    value = _as_float(name, value)
    _require(value > 0.0, name, "> 0", value)
    return value


@dataclass(frozen=True)
class Rotor:
    """One rotary-wing UAV's propulsion constants: the rotor of eq. (speedxy) and the weight W_i of eq. (speedz).

    ``P_hor(v) = P0 (1 + 3 v^2 / U_tip^2) + d0 rho s A v^3 / 2 + P1 (sqrt(1 + v^4 / (4 v0^4)) - v^2 / (2 v0^2))^(1/2)``
    and ``P_ver(v_z) = W v_z`` for a climb. The weight is here, with the rotor, because it is the same UAV's
    property and Zeng's P1 and v0 follow from it (a heavier UAV needs more induced power), so a UAV's weight and
    rotor change together. The air density rho is the atmosphere's, shared by both UAVs
    (``Scenario.air_density_kg_m3``). Hashable and immutable; every field must be finite and > 0.
    """

    blade_power_w: float = _f(79.86, "W", "blade profile power P0", _ZENG)
    induced_power_w: float = _f(88.63, "W", "induced power in hover P1", _ZENG)
    tip_speed_mps: float = _f(120.0, "m/s", "rotor blade tip speed U_tip", _ZENG)
    induced_velocity_mps: float = _f(4.03, "m/s", "mean rotor induced velocity in hover v0", _ZENG)
    fuselage_drag_ratio: float = _f(0.6, "-", "fuselage drag ratio d0", _ZENG)
    rotor_solidity: float = _f(0.05, "-", "rotor solidity s", _ZENG)
    disc_area_m2: float = _f(0.503, "m^2", "rotor disc area A", _ZENG)
    weight_n: float = _f(20.0, "N", "weight W (vertical power W v_z, eq. speedz)", _ZENG)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _rotor_value(f"rotor.{f.name}", getattr(self, f.name)))

    def replace(self, **changes: float) -> "Rotor":
        """A validated copy with ``changes`` (field names of :class:`Rotor`)."""
        unknown = sorted(set(changes) - set(_ROTOR_NAMES))
        if unknown:
            raise ScenarioError(f"rotor: unknown keys {unknown}; valid keys are {list(_ROTOR_NAMES)}")
        return dataclasses.replace(self, **changes)

    def power_kwargs(self, air_density: float) -> dict[str, float]:
        """Keyword arguments of :func:`physics.propulsion_power_horizontal` (eq. speedxy) in air of ``air_density``."""
        return {kwarg: air_density if name is None else getattr(self, name) for kwarg, name in _POWER_KWARGS.items()}


_ROTOR_NAMES = tuple(f.name for f in dataclasses.fields(Rotor))
#: keyword of physics.propulsion_power_horizontal -> Rotor field (None: the Scenario's air density)
_POWER_KWARGS = {"p0": "blade_power_w", "p1": "induced_power_w", "tip_speed": "tip_speed_mps",
                 "induced_velocity": "induced_velocity_mps", "fuselage_drag_ratio": "fuselage_drag_ratio",
                 "air_density": None, "rotor_solidity": "rotor_solidity", "disc_area": "disc_area_m2"}
#: The Scenario fields holding a Rotor, by UAV; in version 1 their constants are the flat keys ``<uav>_<field>``.
_ROTOR_FIELDS = {"u": "u_rotor", "j": "j_rotor"}
#: flat (version-1) rotor key -> (Scenario field, Rotor field), e.g. ``u_tip_speed_mps`` -> (``u_rotor``, ...)
_FLAT_ROTOR = {f"{uav}_{name}": (key, name) for uav, key in _ROTOR_FIELDS.items() for name in _ROTOR_NAMES}
_FLAT_OF = {where: flat for flat, where in _FLAT_ROTOR.items()}

#: Every key of a version-1 scenario file (no ``schema_version``), frozen: :meth:`Scenario.canonical_dict`, which
#: cache keys hash, always holds exactly these (a field added later only where it differs from its default).
V1_KEYS = frozenset((
    "duration_s", "slot_s", "u_start_m", "u_end_m", "j_start_m", "j_end_m", "e_start_m", "e_end_m", "gd_xy_m",
    "pu_xy_m", "h_min_m", "h_max_m", "v_xy_max_mps", "v_z_max_mps", "d_min_m", "r_e_m", "noise_power_w", "rho0",
    "mu", "alpha_los", "alpha_nlos", "alpha_pu", "plos_a", "plos_b", "p_gd_avg_w", "p_gd_max_w", "p_j_avg_w",
    "p_j_max_w", "gamma_w", "r_min_bps_hz", "u_hor_budget_w", "u_ver_budget_w", "j_hor_budget_w", "j_ver_budget_w",
    *(f"{uav}_{name}" for uav in "uj" for name in ("blade_power_w", "induced_power_w", "tip_speed_mps",
                                                    "induced_velocity_mps", "fuselage_drag_ratio",
                                                    "rotor_solidity", "disc_area_m2", "weight_n")),
    "air_density_kg_m3"))


def _rotor_field(uav: str):
    name = {"u": "U", "j": "J"}[uav]
    return field(default=Rotor(), metadata={"doc": f"{name}'s rotor constants and weight "
                                            "(eqs. speedxy, speedz)", "source": _ZENG, "owner": name})


@dataclass(frozen=True)
class Scenario:
    """Every parameter of the dual-UAV secure underlay system (Table III), in SI units.

    Construct with :meth:`paper_default`, change with :meth:`replace`, store with :meth:`save` /
    :meth:`load`. Instances are immutable and validated on construction: an impossible scenario
    raises :class:`ScenarioError` naming the field and the allowed range.
    """

    # --- time ---
    duration_s: float = _f(40.0, "s", "flight duration T")
    slot_s: float = _f(1.0, "s", "slot length delta_t; N = T / delta_t slots")
    # --- endpoints and eavesdropper track ---
    u_start_m: tuple = _f((-200.0, 0.0, 30.0), _XY3, "U's initial position [q_U^I, z_U^I]")
    u_end_m: tuple = _f((200.0, 0.0, 30.0), _XY3, "U's final position [q_U^F, z_U^F]")
    j_start_m: tuple = _f((-200.0, 0.0, 50.0), _XY3, "J's initial position [q_J^I, z_J^I]")
    j_end_m: tuple = _f((200.0, 0.0, 50.0), _XY3, "J's final position [q_J^F, z_J^F]")
    e_start_m: tuple = _f((-250.0, 150.0, 85.0), _XY3, "start of E's estimated track [q_E^I, z_E]")
    e_end_m: tuple = _f((250.0, -150.0, 85.0), _XY3, "end of E's estimated track [q_E^F, z_E]",
                        "Table III; E is assumed to fly this line at constant speed over the N slots")
    # --- ground nodes ---
    gd_xy_m: tuple = _f(((-150.0, 50.0), (-90.0, -60.0), (60.0, 60.0), (160.0, -50.0)), "x, y in m per GD",
                        "horizontal positions w_k of the K GDs", "Table III matrix: row 1 is x, row 2 is y")
    pu_xy_m: tuple = _f((-150.0, 60.0), "x, y in m", "horizontal position w_P of the primary user P",
                        "not given; the text places P close to D1, so 10 m from it")
    # --- flight limits ---
    h_min_m: float = _f(30.0, "m", "minimum altitude H_min of U and J (p01p)")
    h_max_m: float = _f(150.0, "m", "maximum altitude H_max of U and J (p01p)")
    v_xy_max_mps: float = _f(25.0, "m/s", "maximum horizontal speed V_xy (p01k)")
    v_z_max_mps: float = _f(10.0, "m/s", "maximum vertical speed V_z (p01m)")
    d_min_m: float = _f(15.0, "m", "minimum safe distance D_min between U, J and E (p01q)")
    r_e_m: float = _f(10.0, "m", "radius r_E of E's horizontal location error")
    # --- channel ---
    noise_power_w: float = _f(1e-13, "W", "noise power sigma^2", "Table III: -100 dBm")
    rho0: float = _f(1e-6, "linear", "channel gain rho_0 at 1 m", "Table III: -60 dB")
    mu: float = _f(0.01, "linear", "extra NLoS attenuation mu", "Table III: -20 dB")
    alpha_los: float = _f(2.2, "-", "LoS path-loss exponent alpha_L")
    alpha_nlos: float = _f(3.4, "-", "NLoS path-loss exponent alpha_N")
    alpha_pu: float = _f(3.0, "-", "D_k -> P path-loss exponent alpha_P (eq. IT)",
                         "not given; 3 for a terrestrial link, steeper than the air links' 2.2")
    plos_a: float = _f(11.95, "-", "LoS-probability constant a (degrees)")
    plos_b: float = _f(0.14, "-", "LoS-probability constant b (1/degree)")
    # --- transmit powers and thresholds ---
    p_gd_avg_w: float = _f(0.05, "W", "average GD power P_K^ave, one budget shared by all GDs (p01b)")
    p_gd_max_w: float = _f(0.2, "W", "peak GD power P_K^max (p01c)")
    p_j_avg_w: float = _f(0.025, "W", "average jamming power P_J^ave (p01f)")
    p_j_max_w: float = _f(0.1, "W", "peak jamming power P_J^max (p01g)")
    gamma_w: float = _f(10.0**-10.5, "W", "interference threshold Gamma at P (IT)", "Table III: -105 dB (dBW)")
    r_min_bps_hz: float = _f(0.3, "bps/Hz", "minimum average secrecy SE R_min of every GD (p01r)")
    # --- propulsion budgets, averaged over the N - 1 flight intervals ---
    u_hor_budget_w: float = _f(175.0, "W", "U's average horizontal propulsion power budget (p01d)")
    u_ver_budget_w: float = _f(65.0, "W", "U's average vertical propulsion power budget (p01e)")
    j_hor_budget_w: float = _f(130.0, "W", "J's average horizontal propulsion power budget (p01d)")
    j_ver_budget_w: float = _f(30.0, "W", "J's average vertical propulsion power budget (p01e)")
    # --- rotor model (speedxy, speedz), per UAV ---
    u_rotor: Rotor = _rotor_field("u")
    j_rotor: Rotor = _rotor_field("j")
    air_density_kg_m3: float = _f(1.225, "kg/m^3", "air density rho", _ZENG)

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(f.default, Rotor):
                object.__setattr__(self, f.name, _as_rotor(f.name, value))
            elif isinstance(f.default, tuple):
                object.__setattr__(self, f.name, _as_tuple(f.name, value, np.shape(f.default)[1:]
                                                           if f.name == "gd_xy_m" else np.shape(f.default)))
            else:
                object.__setattr__(self, f.name, _as_float(f.name, value))
        _validate(self)

    @classmethod
    def paper_default(cls) -> "Scenario":
        """Table III of the paper plus the documented defaults for what it leaves open."""
        return cls(noise_power_w=units.dbm_to_watt(-100.0), rho0=units.db_to_linear(-60.0),
                   mu=units.db_to_linear(-20.0), gamma_w=units.dbw_to_watt(-105.0))

    _DB_ALIASES = {"gamma_db": ("gamma_w", units.dbw_to_watt), "noise_power_dbm": ("noise_power_w", units.dbm_to_watt),
                   "rho0_db": ("rho0", units.db_to_linear), "mu_db": ("mu", units.db_to_linear)}

    def replace(self, **changes: Any) -> "Scenario":
        """A validated copy with ``changes``; ``gamma_db``, ``noise_power_dbm``, ``rho0_db``, ``mu_db`` convert.

        A rotor is given whole (``u_rotor=Rotor(...)`` or a dict of its fields, the missing ones at their defaults)
        or one constant at a time by its version-1 key (``u_tip_speed_mps=100.0``: the rest stay this scenario's).
        """
        for alias, (name, convert) in self._DB_ALIASES.items():
            if alias in changes:
                if name in changes:
                    raise ScenarioError(f"scenario: give {alias} or {name}, not both")
                value = _as_float(alias, changes.pop(alias))
                try:
                    changes[name] = convert(value)
                except OverflowError:
                    raise ScenarioError(f"scenario.{alias}: {value} dB is out of range (it overflows in "
                                        f"{name})") from None
        _check_known(changes, [f.name for f in dataclasses.fields(self)] + list(_FLAT_ROTOR))
        return dataclasses.replace(self, **_nest_flat_rotors(changes, self))

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        """``schema_version`` (:data:`SCHEMA_VERSION`) and one key per parameter (SI units in the key names):
        JSON-ready lists for vectors, an object of :class:`Rotor` fields for ``u_rotor`` and ``j_rotor``."""
        return {"schema_version": SCHEMA_VERSION,
                **{f.name: _json_value(getattr(self, f.name)) for f in dataclasses.fields(self)}}

    def canonical_dict(self) -> dict[str, Any]:
        """The scenario as cache keys hash it (:func:`solvers.result.cache_key`): the version-1 form.

        Exactly the keys :data:`V1_KEYS` (the rotor constants flat, ``u_tip_speed_mps``) with :meth:`to_dict`'s
        values, plus a key added after version 1 only where its value differs from its default. A scenario read from
        an old file therefore keeps its key when a parameter with a default is added or the format is reorganised,
        and its shipped and cached solver results stay found.
        """
        values = _flat_dict(type(self), lambda f: getattr(self, f.name))
        defaults = _flat_dict(type(self), _field_default)
        return {k: v for k, v in values.items() if k in V1_KEYS or v != defaults[k]}

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | os.PathLike | None = None) -> "Scenario":
        """Inverse of :meth:`to_dict`, for every ``schema_version`` from 1 (none given: the flat rotor keys) to
        :data:`SCHEMA_VERSION`.

        A key missing from ``data`` takes the field's default; the first time in this process a given set of keys is
        missing, one line on the ``uav_secure_env.scenario`` logger names them and ``source`` (the file). An unknown
        key or a newer ``schema_version`` is a :class:`ScenarioError` naming it.
        """
        if not isinstance(data, dict):
            raise ScenarioError(f"scenario: expected a JSON object of parameters, got {type(data).__name__}")
        values = dict(data)
        version = _schema_version(values.pop("schema_version", 1))
        expected = _file_keys(cls, version)
        nested_in_v1 = version == 1 and any(key in values for key in _ROTOR_FIELDS.values())
        _check_known(values, expected, " (a file without schema_version is version 1, whose rotor constants are flat "
                     "keys such as u_tip_speed_mps)" if nested_in_v1 else "")
        missing = [k for k in expected if k not in values]
        missing += [f"{key}.{name}" for key in _ROTOR_FIELDS.values() if isinstance(values.get(key), dict)
                    for name in _ROTOR_NAMES if name not in values[key]]
        if missing:
            _note_defaults(missing, version, source)
        return cls(**_nest_flat_rotors(values, None))

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    def save(self, path: str | os.PathLike) -> None:
        """Write the scenario JSON (the current ``schema_version``) atomically (temporary file, then rename)."""
        atomic_write_text(path, self.to_json() + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Scenario":
        """Read a scenario JSON written by :meth:`save` (or by ``python -m uav_secure_env scenario``), of any
        ``schema_version`` :meth:`from_dict` reads.

        A bad file raises :class:`ScenarioError` with the path, then the field and its allowed range.
        """
        data = read_json(path, "scenario", ScenarioError)
        try:
            return cls.from_dict(data, source=path)
        except ScenarioError as exc:
            raise ScenarioError(f"scenario file {path}: {exc}") from None

    @classmethod
    def describe(cls) -> list[dict[str, Any]]:
        """One row per parameter: key (``u_rotor.tip_speed_mps`` for a rotor constant), its value in
        :meth:`paper_default`, unit, meaning, source (the README's parameter table)."""
        paper = cls.paper_default()
        rows = []
        for f in dataclasses.fields(cls):
            value = _json_value(getattr(paper, f.name))
            if isinstance(f.default, Rotor):
                rows += [{"key": f"{f.name}.{g.name}", "default": value[g.name], "unit": g.metadata["unit"],
                          "doc": f"{f.metadata['owner']}'s {g.metadata['doc']}", "source": g.metadata["source"]}
                         for g in dataclasses.fields(Rotor)]
            else:
                rows.append({"key": f.name, "default": value, "unit": f.metadata["unit"], "doc": f.metadata["doc"],
                             "source": f.metadata["source"]})
        return rows

    # ------------------------------------------------------------------ derived quantities
    @property
    def n_slots(self) -> int:
        """N = T / delta_t."""
        return int(round(self.duration_s / self.slot_s))

    @property
    def n_gds(self) -> int:
        """K, the number of GDs."""
        return len(self.gd_xy_m)

    @cached_property
    def gd_xy(self) -> np.ndarray:
        """``[K, 2]`` GD positions (read-only array)."""
        return _frozen(self.gd_xy_m)

    @cached_property
    def pu_xy(self) -> np.ndarray:
        return _frozen(self.pu_xy_m)

    @cached_property
    def gd_pu_mean_gain(self) -> np.ndarray:
        """``[K]`` mean D_k -> P gains E[h_kP] (eq. IT)."""
        d = np.hypot(*(self.gd_xy - self.pu_xy).T)
        return _frozen(physics.mean_gain_gd_to_pu(d, rho0=self.rho0, alpha_pu=self.alpha_pu))

    @cached_property
    def e_track(self) -> np.ndarray:
        """``[N, 3]`` E's estimated position per slot: constant speed from e_start_m to e_end_m."""
        return _frozen(constant_speed_track(self.e_start_m, self.e_end_m, self.n_slots))

    def endpoints(self, uav: str) -> tuple[np.ndarray, np.ndarray]:
        """Start and end positions of ``uav`` ('u' or 'j') as arrays."""
        return np.array(getattr(self, f"{uav}_start_m")), np.array(getattr(self, f"{uav}_end_m"))

    def rotor(self, uav: str) -> dict[str, float]:
        """Keyword arguments of :func:`physics.propulsion_power_horizontal` (eq. speedxy) for ``uav`` ('u' or 'j'):
        its :class:`Rotor` (``u_rotor`` / ``j_rotor``) in this scenario's air."""
        return getattr(self, f"{uav}_rotor").power_kwargs(self.air_density_kg_m3)

    def weight(self, uav: str) -> float:
        """The weight W_i of ``uav`` in N (eq. speedz)."""
        return getattr(self, f"{uav}_rotor").weight_n

    def budgets(self, uav: str) -> tuple[float, float]:
        """(horizontal, vertical) average propulsion budgets of ``uav`` in W."""
        return getattr(self, f"{uav}_hor_budget_w"), getattr(self, f"{uav}_ver_budget_w")

    def with_slot_averaged_budgets(self) -> "Scenario":
        """The paper's literal reading of (p01d, p01e): budgets averaged over N slots, not N - 1 intervals.

        (p01d) writes ``(1/N) sum_{n=1}^{N} P[n]`` although only N - 1 intervals are flown; with no
        propulsion counted for slot N that allows ``N / (N - 1)`` times the energy of this toolkit's
        default. The returned scenario scales all four propulsion budgets by that factor, so that
        averaging over the N - 1 intervals reproduces the literal constraint.
        """
        f = self.n_slots / (self.n_slots - 1)
        return self.replace(u_hor_budget_w=self.u_hor_budget_w * f, u_ver_budget_w=self.u_ver_budget_w * f,
                            j_hor_budget_w=self.j_hor_budget_w * f, j_ver_budget_w=self.j_ver_budget_w * f)

    def minimum_budgets(self, uav: str) -> tuple[float, float]:
        """The smallest (horizontal, vertical) average budgets any trajectory of ``uav`` needs."""
        start, end = self.endpoints(uav)
        flight_time = (self.n_slots - 1) * self.slot_s
        mean_speed = float(np.hypot(*(end[:2] - start[:2]))) / flight_time
        hor = _minimum_mean_horizontal_power(mean_speed, self.v_xy_max_mps, getattr(self, f"{uav}_rotor"),
                                             self.air_density_kg_m3)
        ver = self.weight(uav) * max(end[2] - start[2], 0.0) / flight_time
        return hor, ver


@lru_cache(maxsize=256)
def _minimum_mean_horizontal_power(mean_speed: float, max_speed: float, rotor: Rotor, air_density: float) -> float:
    """Cached :func:`physics.minimum_mean_horizontal_power` (a convex hull of 4001 points, ~20 ms): scenarios
    drawn by the randomiser share their endpoints and rotors, so validating them costs almost nothing."""
    return physics.minimum_mean_horizontal_power(mean_speed, max_speed=max_speed,
                                                 rotor=rotor.power_kwargs(air_density))


def paper_default() -> Scenario:
    """Shorthand for :meth:`Scenario.paper_default`."""
    return Scenario.paper_default()


# ---------------------------------------------------------------------- helpers

def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file in the same folder and an atomic rename."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a crash leaves either the old file or the new one, never a part.

    The temporary file ``.<name>.<random>.tmp`` in the same folder is created with the usual
    permissions (``0o666`` less the umask), flushed to disk, then renamed over ``path``.
    """
    path = Path(path)
    if path.is_dir():  # checked first: os.replace would name the temporary file in its error
        raise IsADirectoryError(errno.EISDIR, "Is a directory (cannot write a file there)", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def fsync_dir(folder: str | os.PathLike) -> None:
    """Flush a folder's entries (a rename) to disk where the platform allows it; best effort."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def read_text(path: str | os.PathLike, what: str, error: type[ValueError] = ValueError,
              max_bytes: int | None = None) -> str:
    """The UTF-8 text of ``path``; a missing, unreadable, oversized (over ``max_bytes``, default
    :data:`MAX_FILE_BYTES`) or non-UTF-8 file raises ``error`` naming ``what``, the path and the reason."""
    limit = MAX_FILE_BYTES if max_bytes is None else max_bytes
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise error(f"{what} file {path}: cannot read ({exc.strerror or exc})") from None
    except ValueError as exc:  # e.g. an embedded NUL in the path
        raise error(f"{what} file {path!r}: invalid path ({exc})") from None
    if len(data) > limit:
        raise error(f"{what} file {path}: larger than {limit / 2**20:g} MiB, far above any file this project writes; "
                    "is it the right file?")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} file {path}: not UTF-8 text (byte {exc.start})") from None


def read_json(path: str | os.PathLike, what: str, error: type[ValueError] = ValueError):
    """Parse the JSON file ``path``; an unreadable or malformed file raises ``error`` naming ``what``.

    A missing file, a folder, an unreadable, oversized (:func:`read_text`) or non-UTF-8 file, malformed JSON
    (truncated, empty, nested too deeply, numbers too long) all end in ``error`` with the path and the reason.
    """
    text = read_text(path, what, error)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{what} file {path}: not valid JSON ({exc})") from None
    except (ValueError, RecursionError) as exc:  # over-long integers, absurd nesting
        raise error(f"{what} file {path}: not usable JSON ({type(exc).__name__}: {exc})") from None


def constant_speed_track(start, end, n: int) -> np.ndarray:
    """``n`` points at constant spacing from ``start`` to ``end`` (inclusive); numpy, or JAX for JAX arrays (the
    compiled search, :mod:`uav_secure_env.compiled_search.tracks`)."""
    xp = namespace(start, end)
    if not traced(xp):
        xp, start, end = np, np.asarray(start, float), np.asarray(end, float)
    s = xp.asarray(np.linspace(0.0, 1.0, n))[:, None]
    return (1.0 - s) * start + s * end


def _frozen(value) -> np.ndarray:
    arr = np.array(value, dtype=float)
    arr.setflags(write=False)
    return arr


def _check_known(keys, known, note: str = "") -> None:
    unknown = sorted(set(keys) - set(known))
    if unknown:
        raise ScenarioError(f"scenario: unknown keys {unknown}{note}; valid keys are printed by "
                            "`python -m uav_secure_env scenario --describe`")


def _schema_version(value) -> int:
    """A file's ``schema_version``, from 1 to :data:`SCHEMA_VERSION`."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ScenarioError(f"scenario.schema_version: must be an integer in [1, {SCHEMA_VERSION}]; got "
                            f"{_short(value)}")
    if value > SCHEMA_VERSION:
        raise ScenarioError(f"scenario.schema_version: {value} is newer than this code reads (1 to {SCHEMA_VERSION}); "
                            "update uav-secure-env to read this file")
    return int(value)


def _file_keys(cls: type[Scenario], version: int) -> list[str]:
    """The keys a scenario file of ``version`` holds: the fields, and in version 1 the rotors' constants flat."""
    names = [f.name for f in dataclasses.fields(cls)]
    if version > 1:
        return names
    return [n for n in names if n not in _ROTOR_FIELDS.values()] + list(_FLAT_ROTOR)


_log = logging.getLogger(__name__)
#: The sets of missing keys already noted in this process (a suite's files all miss the same ones).
_NOTED_MISSING: set[frozenset[str]] = set()


def _note_defaults(missing: list[str], version: int, source) -> None:
    """Say once per process per set of missing keys that their defaults were used."""
    if frozenset(missing) in _NOTED_MISSING:
        return
    _NOTED_MISSING.add(frozenset(missing))
    where = f"scenario file {source}" if source is not None else "scenario"
    _log.warning("%s (schema_version %d) has no %s: using the defaults (`python -m uav_secure_env scenario "
                 "--describe`); said once for every file without these keys", where, version, ", ".join(missing))


def _nest_flat_rotors(values: dict[str, Any], base: Scenario | None) -> dict[str, Any]:
    """``values`` with the version-1 rotor keys (``u_tip_speed_mps``) folded into ``u_rotor`` / ``j_rotor``, each
    value checked under the key it came as; a rotor's other constants are ``base``'s (Rotor's defaults if None)."""
    out: dict[str, Any] = {}
    flat: dict[str, dict[str, float]] = {}
    for key, value in values.items():
        if key in _FLAT_ROTOR:
            rotor_key, name = _FLAT_ROTOR[key]
            flat.setdefault(rotor_key, {})[name] = _rotor_value(key, value)
        else:
            out[key] = value
    for rotor_key, changes in flat.items():
        if rotor_key in out:
            raise ScenarioError(f"scenario: give {rotor_key} or {', '.join(_FLAT_OF[rotor_key, n] for n in changes)}, "
                                "not both")
        out[rotor_key] = (getattr(base, rotor_key) if base is not None else Rotor()).replace(**changes)
    return out


def _as_rotor(name: str, value) -> Rotor:
    """``value`` as a :class:`Rotor`: one already, or a JSON object of its fields (the missing ones at their
    defaults)."""
    if isinstance(value, Rotor):
        return value
    if not isinstance(value, dict):
        raise ScenarioError(f"scenario.{name}: expected an object with keys {list(_ROTOR_NAMES)}, got "
                            f"{_short(value)}")
    unknown = sorted(set(value) - set(_ROTOR_NAMES))
    if unknown:
        raise ScenarioError(f"scenario.{name}: unknown keys {unknown}; valid keys are {list(_ROTOR_NAMES)}")
    return Rotor(**{k: _rotor_value(f"{name}.{k}", v) for k, v in value.items()})


def _json_value(value):
    """A field's value as a JSON file holds it: lists for vectors, an object for a :class:`Rotor`."""
    if isinstance(value, Rotor):
        return {name: getattr(value, name) for name in _ROTOR_NAMES}
    return np.asarray(value).tolist() if isinstance(value, tuple) else value


def _field_default(f: dataclasses.Field):
    """A field's default, a ``default_factory``'s included."""
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def _flat_dict(cls: type[Scenario], value_of) -> dict[str, Any]:
    """``value_of(field)`` per field of ``cls`` as JSON values, the rotors' constants flat (the version-1 keys)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        value = _json_value(value_of(f))
        if isinstance(f.default, Rotor):
            out.update({_FLAT_OF[f.name, name]: v for name, v in value.items()})
        else:
            out[f.name] = value
    return out


def _contains_bool(value, depth: int = 0) -> bool:
    """True if a (nested) list holds a JSON ``true``/``false``, which numpy would quietly read as 1/0."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype == bool
    if isinstance(value, (list, tuple)) and depth < 3:
        return any(_contains_bool(v, depth + 1) for v in value)
    return False


def is_seed(value) -> bool:
    """Whether ``value`` is a seed ``reset(seed=...)`` takes: an integer >= 0 (not a boolean)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)) and value >= 0


def real_numbers(values, name: str) -> np.ndarray:
    """``values`` as a float array if they are real numbers (ints or floats); booleans (even one among numbers),
    complex numbers, strings and other objects are a ValueError naming ``name``, never silently converted (True as
    1, "0.5" as 0.5, the imaginary part dropped). The one rule for actions and plan entries."""
    if isinstance(values, np.ndarray) and values.dtype.kind == "f":
        return values
    try:
        a = np.asarray(values)
    except (TypeError, ValueError, OverflowError) as exc:  # ragged nesting
        raise ValueError(f"{name}: expected numbers, got {values!r:.80} ({exc})") from None
    kind = "b" if _contains_bool(values) else a.dtype.kind  # [0.5, True] reads as floats
    if kind not in "iuf":
        what = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes"}.get(kind, f"{a.dtype} values")
        raise ValueError(f"{name}: expected real numbers, got {what} ({values!r:.80})")
    return a.astype(float)


def _as_tuple(name: str, value, shape: tuple) -> tuple:
    want = f"[K >= 1, {shape[0]}]" if name == "gd_xy_m" else str(list(shape))
    if name == "gd_xy_m" and isinstance(value, (list, tuple, np.ndarray)) and len(value) > MAX_GDS:  # before numpy
        raise ScenarioError(f"scenario.gd_xy_m: must be at most {MAX_GDS} GDs (rows); got K = {len(value)}")
    if isinstance(value, (str, bytes, dict)) or _contains_bool(value):
        raise ScenarioError(f"scenario.{name}: expected numbers of shape {want}, got {_short(value)}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ScenarioError(f"scenario.{name}: expected numbers of shape {want}, got {_short(value)}") from None
    ok = arr.shape == shape if name != "gd_xy_m" else (arr.ndim == 2 and arr.shape[1:] == shape and len(arr) >= 1)
    if not ok:
        raise ScenarioError(f"scenario.{name}: expected shape {want}, got {list(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(f"scenario.{name}: must be finite, got {arr.tolist()}")
    return tuple(tuple(row) for row in arr.tolist()) if arr.ndim == 2 else tuple(arr.tolist())


def _validate(s: Scenario) -> None:
    """Reject impossible scenarios, naming the field and the allowed range."""
    positive = ["duration_s", "slot_s", "h_min_m", "v_xy_max_mps", "v_z_max_mps", "noise_power_w", "rho0", "mu",
                "alpha_los", "alpha_pu", "plos_a", "plos_b", "p_gd_max_w", "p_j_max_w", "gamma_w",
                "air_density_kg_m3"]
    for name in positive:
        _require(getattr(s, name) > 0.0, name, "> 0", getattr(s, name))
    for name in ("d_min_m", "r_e_m", "p_gd_avg_w", "p_j_avg_w", "r_min_bps_hz", "u_hor_budget_w", "u_ver_budget_w",
                 "j_hor_budget_w", "j_ver_budget_w"):
        _require(getattr(s, name) >= 0.0, name, ">= 0", getattr(s, name))
    _require(s.p_gd_avg_w > 0.0 or s.r_min_bps_hz == 0.0, "p_gd_avg_w", f"> 0 while r_min_bps_hz > 0 "
             f"({s.r_min_bps_hz} bps/Hz): with no GD power no GD reaches R_min", s.p_gd_avg_w)
    ratio = s.duration_s / s.slot_s
    _require(math.isfinite(ratio) and abs(ratio - round(ratio)) < 1e-9 * max(ratio, 1.0) and round(ratio) >= 2,
             "duration_s", f"an integer multiple >= 2 of slot_s ({s.slot_s} s)", s.duration_s)
    _require(s.gamma_w <= MAX_GAMMA_W, "gamma_w", f"<= {MAX_GAMMA_W:g} W ({units.watt_to_dbw(MAX_GAMMA_W):g} dBW): "
             "far above any interference the GDs and J can cause, so a larger limit changes nothing and only "
             "overflows the solver's terms", s.gamma_w)
    _require(s.n_slots <= MAX_SLOTS, "duration_s", f"at most {MAX_SLOTS} slots of slot_s ({s.slot_s} s), i.e. "
             f"<= {MAX_SLOTS * s.slot_s:.6g} s", f"{s.duration_s} (N = {s.n_slots})")
    for name in ("u_start_m", "u_end_m", "j_start_m", "j_end_m", "e_start_m", "e_end_m", "gd_xy_m", "pu_xy_m"):
        biggest = float(np.max(np.abs(getattr(s, name))))
        _require(biggest <= MAX_LENGTH_M, name, f"coordinates within +-{MAX_LENGTH_M:.0e} m", biggest)
    for name in ("h_max_m", "d_min_m", "r_e_m"):
        _require(getattr(s, name) <= MAX_LENGTH_M, name, f"<= {MAX_LENGTH_M:.0e} m", getattr(s, name))
    for name in ("v_xy_max_mps", "v_z_max_mps"):
        reach = getattr(s, name) * (s.n_slots - 1) * s.slot_s
        _require(reach <= MAX_LENGTH_M, name, f"<= {MAX_LENGTH_M / ((s.n_slots - 1) * s.slot_s):.6g} m/s (the "
                 f"reach over the N - 1 intervals must stay within {MAX_LENGTH_M:.0e} m)", getattr(s, name))
    _require(s.plos_a <= 90.0, "plos_a", "in (0, 90] (an elevation angle in degrees)", s.plos_a)
    _require(s.plos_b <= 5.0, "plos_b", "in (0, 5] per degree (Al-Hourani's b is about 0.1 to 0.5)", s.plos_b)
    for name in ("alpha_los", "alpha_nlos", "alpha_pu"):
        _require(getattr(s, name) <= 10.0, name, "in (0, 10] (a path-loss exponent)", getattr(s, name))
    _require(s.h_min_m < s.h_max_m, "h_min_m", f"< h_max_m ({s.h_max_m} m)", s.h_min_m)
    _require(s.mu <= 1.0, "mu", "in (0, 1] (an attenuation)", s.mu)
    _require(s.alpha_nlos >= s.alpha_los, "alpha_nlos", f">= alpha_los ({s.alpha_los})", s.alpha_nlos)
    for uav in "uj":
        for end in ("start", "end"):
            name = f"{uav}_{end}_m"
            z = getattr(s, name)[2]
            _require(s.h_min_m <= z <= s.h_max_m, name, f"at an altitude in [h_min_m, h_max_m] = "
                     f"[{s.h_min_m}, {s.h_max_m}] m", z)
    for name in ("e_start_m", "e_end_m"):
        _require(getattr(s, name)[2] > 0.0, name, "at an altitude > 0 m", getattr(s, name)[2])
    _validate_rotors(s)
    flight_time = (s.n_slots - 1) * s.slot_s
    for uav in "uj":
        start, end = s.endpoints(uav)
        dxy = float(np.hypot(*(end[:2] - start[:2])))
        reach = flight_time * s.v_xy_max_mps
        _require(dxy <= reach * (1 + 1e-12), f"{uav}_end_m", f"within {reach:.6g} m horizontally of {uav}_start_m "
                 f"(N - 1 = {s.n_slots - 1} slots at v_xy_max_mps = {s.v_xy_max_mps})", f"{dxy:.6g} m")
        dz = abs(end[2] - start[2])
        reach_z = flight_time * s.v_z_max_mps
        _require(dz <= reach_z * (1 + 1e-12), f"{uav}_end_m", f"within {reach_z:.6g} m vertically of {uav}_start_m "
                 f"(N - 1 = {s.n_slots - 1} slots at v_z_max_mps = {s.v_z_max_mps})", f"{dz:.6g} m")
        need_hor, need_ver = s.minimum_budgets(uav)
        hor, ver = s.budgets(uav)
        _require(hor >= need_hor - 1e-3, f"{uav}_hor_budget_w", f">= {need_hor:.4f} W, the least any trajectory "
                 f"from {uav}_start_m to {uav}_end_m needs", hor)
        _require(ver >= need_ver - 1e-9, f"{uav}_ver_budget_w", f">= {need_ver:.4f} W, the least the net climb "
                 "needs", ver)
    gd = np.asarray(s.gd_xy_m)
    track = constant_speed_track(s.e_start_m, s.e_end_m, s.n_slots)[:, :2]
    closest = np.min(np.hypot(*(track[:, None, :] - gd[None, :, :]).transpose(2, 0, 1)), axis=0)
    worst = int(np.argmin(closest - s.r_e_m))
    _require(closest[worst] >= s.r_e_m, "r_e_m", f"<= the closest approach of E's estimated track to every GD "
             f"(D{worst + 1}: {closest[worst]:.6g} m)", s.r_e_m)
    d_pu = np.hypot(*(gd - np.asarray(s.pu_xy_m)).T)
    _require(bool(np.all(d_pu > 0.0)), "pu_xy_m", "apart from every GD (E[h_kP] = rho0 / d_kP^alpha_P)",
             list(s.pu_xy_m))
    _validate_channel(s)


def _validate_channel(s: Scenario) -> None:
    """Reject channel parameters whose physics overflows, which would give inf or NaN rewards.

    Checked at the extremes the environment can reach: the largest SNR (peak GD power at the
    shortest ground-to-air distance, min(H_min, z_E)) and the largest interference at P relative
    to Gamma.
    """
    with np.errstate(all="ignore"):  # numpy floats: an overflow gives inf (checked below), not an exception
        d = np.float64(min(s.h_min_m, s.e_start_m[2], s.e_end_m[2]))
        gain = max(s.rho0 * d ** -s.alpha_los, s.mu * s.rho0 * d ** -s.alpha_nlos) if d > 0 else math.inf
        snr = s.p_gd_max_w * gain / s.noise_power_w
        _require(math.isfinite(snr) and snr < 1e300, "noise_power_w", "large enough that the peak SNR "
                 f"p_gd_max_w * rho0 * d^-alpha / noise_power_w at the closest distance d = {d:.6g} m stays finite "
                 "(or h_min_m, E's altitude larger, or rho0, p_gd_max_w smaller)",
                 f"{s.noise_power_w} (peak SNR {snr:.3g})")
        h = np.float64(s.h_min_m)
        jam = max(s.rho0 * h ** -s.alpha_los, s.mu * s.rho0 * h ** -s.alpha_nlos) * s.p_j_max_w
        d_pu = np.hypot(*(np.asarray(s.gd_xy_m) - np.asarray(s.pu_xy_m)).T)
        gd = s.p_gd_max_w * float(np.max(s.rho0 * d_pu ** -s.alpha_pu))
        ratio = (jam + gd) / s.gamma_w
        _require(math.isfinite(ratio) and ratio < 1e300, "gamma_w", "large enough that the interference at P "
                 "relative to Gamma stays finite (check pu_xy_m, alpha_pu, p_j_max_w, p_gd_max_w too)",
                 f"{s.gamma_w} (peak interference / Gamma {ratio:.3g})")


def _validate_rotors(s: Scenario) -> None:
    """Reject rotor constants for which the propulsion power (eq. speedxy) over [0, V_xy] is not finite."""
    default_air = type(s).__dataclass_fields__["air_density_kg_m3"].default
    for uav in "uj":
        key = f"{uav}_rotor"
        rotor = getattr(s, key)
        if _rotor_finite(rotor.power_kwargs(s.air_density_kg_m3), s.v_xy_max_mps):
            continue
        # name the parameter that breaks it: the first whose default value repairs the model
        default = Rotor()
        repairs = {("air_density_kg_m3" if name is None else f"{key}.{name}"):
                   (rotor.power_kwargs(default_air) if name is None else
                    rotor.replace(**{name: getattr(default, name)}).power_kwargs(s.air_density_kg_m3))
                   for name in _POWER_KWARGS.values()}
        name = next((n for n, kwargs in repairs.items() if _rotor_finite(kwargs, s.v_xy_max_mps)),
                    f"{key}.tip_speed_mps")
        got = s.air_density_kg_m3 if name == "air_density_kg_m3" else getattr(rotor, name.split(".")[1])
        _require(False, name, f"a value for which {uav.upper()}'s rotor model gives a finite propulsion power over "
                 f"[0, v_xy_max_mps = {s.v_xy_max_mps}] m/s", got)


def _rotor_finite(rotor: dict, v_max: float) -> bool:
    try:
        with np.errstate(all="ignore"):
            p = physics.propulsion_power_horizontal(np.linspace(0.0, v_max, 9), **rotor)
        return bool(np.all(np.isfinite(p))) and float(np.max(p)) < 1e300
    except (OverflowError, ZeroDivisionError, FloatingPointError, ValueError):
        return False
