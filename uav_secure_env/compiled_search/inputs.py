"""A scenario's numbers as the compiled search's inputs: one pytree of arrays and floats, traced under ``jit``.

:func:`search_inputs` reads a :class:`~uav_secure_env.scenario.Scenario` into :class:`SearchInputs`. Its leaves are
data, not constants of the compiled program, so one compilation serves every scenario of the same K and N (the
shapes; the search's compiled functions are cached per shape). The discrete, cheap parts of the search that need no
compiling (the visiting orders, the least-power speeds on their grid) are computed here in numpy.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from .. import physics
from ..policies import _grid_least_power_speed
from ..scenario import Scenario

__all__ = ["SearchInputs", "search_inputs", "channel"]


class SearchInputs(NamedTuple):
    """One scenario's numbers (SI units, as :class:`~uav_secure_env.scenario.Scenario` names them).

    Arrays: ``e_track`` ``[N, 3]`` (E's estimate), ``gd_xy`` ``[K, 2]``, ``gd_gain`` ``[K]`` (each GD's mean gain to
    P), ``pu_xy`` ``[2]``, ``u_start``, ``u_end``, ``j_start``, ``j_end`` ``[3]``. Floats (scalars under ``jit``):
    the rest. ``u_rotor`` and ``j_rotor`` are :func:`~uav_secure_env.physics.propulsion_power_horizontal`'s keyword
    arguments; ``u_v_least`` and ``j_v_least`` the least-power speeds of
    :func:`~uav_secure_env.policies._grid_least_power_speed`; ``channel`` the fields of
    :class:`~uav_secure_env.physics.ChannelConstants`.
    """

    e_track: np.ndarray
    gd_xy: np.ndarray
    gd_gain: np.ndarray
    pu_xy: np.ndarray
    u_start: np.ndarray
    u_end: np.ndarray
    j_start: np.ndarray
    j_end: np.ndarray
    slot_s: float
    v_xy_max: float
    v_z_max: float
    h_min: float
    h_max: float
    d_min: float
    gamma_w: float
    p_gd_avg: float
    p_gd_max: float
    p_j_avg: float
    p_j_max: float
    r_min: float
    u_hor_budget: float
    u_ver_budget: float
    j_hor_budget: float
    j_ver_budget: float
    u_weight: float
    j_weight: float
    u_v_least: float
    j_v_least: float
    u_rotor: dict
    j_rotor: dict
    channel: dict


def search_inputs(scenario: Scenario) -> SearchInputs:
    """``scenario``'s :class:`SearchInputs` (numpy float64 arrays and Python floats)."""
    s = scenario
    u_start, u_end = s.endpoints("u")
    j_start, j_end = s.endpoints("j")
    return SearchInputs(
        e_track=np.array(s.e_track, dtype=float), gd_xy=np.array(s.gd_xy, dtype=float),
        gd_gain=np.array(s.gd_pu_mean_gain, dtype=float), pu_xy=np.array(s.pu_xy, dtype=float),
        u_start=u_start.astype(float), u_end=u_end.astype(float), j_start=j_start.astype(float),
        j_end=j_end.astype(float), slot_s=float(s.slot_s), v_xy_max=float(s.v_xy_max_mps),
        v_z_max=float(s.v_z_max_mps), h_min=float(s.h_min_m), h_max=float(s.h_max_m), d_min=float(s.d_min_m),
        gamma_w=float(s.gamma_w), p_gd_avg=float(s.p_gd_avg_w), p_gd_max=float(s.p_gd_max_w),
        p_j_avg=float(s.p_j_avg_w), p_j_max=float(s.p_j_max_w), r_min=float(s.r_min_bps_hz),
        u_hor_budget=float(s.u_hor_budget_w), u_ver_budget=float(s.u_ver_budget_w),
        j_hor_budget=float(s.j_hor_budget_w), j_ver_budget=float(s.j_ver_budget_w), u_weight=float(s.weight("u")),
        j_weight=float(s.weight("j")), u_v_least=float(_grid_least_power_speed(s, "u")),
        j_v_least=float(_grid_least_power_speed(s, "j")),
        u_rotor={k: float(v) for k, v in s.rotor("u").items()}, j_rotor={k: float(v) for k, v in s.rotor("j").items()},
        channel=dataclasses.asdict(physics.ChannelConstants.of(s)))


def channel(inputs: SearchInputs) -> physics.ChannelConstants:
    """The :class:`~uav_secure_env.physics.ChannelConstants` of ``inputs`` (its fields traced under ``jit``), for
    :func:`~uav_secure_env.physics.slot_kernel`."""
    return physics.ChannelConstants(**inputs.channel)
