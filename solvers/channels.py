"""Per-slot channel quantities of the scheduled GD, computed from :mod:`uav_secure_env.physics`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uav_secure_env import physics
from uav_secure_env.scenario import Scenario

__all__ = ["ScheduledChannels", "scheduled_channels", "jammer_pu_gain"]


@dataclass(frozen=True)
class ScheduledChannels:
    """What the schedule fixes per slot: the GD's position and its channels to E and P.

    Attributes:
        active: ``[N]`` a GD is scheduled.
        w: ``[N, 2]`` position of the scheduled GD (zeros where idle).
        gain_pu: ``[N]`` E[h_kP] of the scheduled GD (eq. IT), zero where idle.
        e_plos, e_h_los, e_h_nlos: ``[N]`` the worst-case D_k -> E channel (P^{L,ub}, h^{L,ub}, h^{N,ub}).
    """

    active: np.ndarray
    w: np.ndarray
    gain_pu: np.ndarray
    e_plos: np.ndarray
    e_h_los: np.ndarray
    e_h_nlos: np.ndarray


def scheduled_channels(s: Scenario, schedule: np.ndarray) -> ScheduledChannels:
    active = np.asarray(schedule) >= 0
    k = np.maximum(schedule, 0)
    w = np.where(active[:, None], s.gd_xy[k], 0.0)
    e = s.e_track
    d_ke = np.hypot(e[:, 0] - s.gd_xy[k, 0], e[:, 1] - s.gd_xy[k, 1])
    plos, h_l, h_n = physics.eavesdropper_channel_ub(d_ke, e[:, 2], r_e=s.r_e_m, **physics.channel_constants(s))
    zero = np.zeros(len(k))
    return ScheduledChannels(active=active, w=w, gain_pu=np.where(active, s.gd_pu_mean_gain[k], 0.0),
                             e_plos=np.where(active, plos, zero), e_h_los=np.where(active, h_l, zero),
                             e_h_nlos=np.where(active, h_n, zero))


def jammer_pu_gain(s: Scenario, j: np.ndarray) -> np.ndarray:
    """``[N]`` J's expected interference at P per watt of jamming power (eq. IT)."""
    d = np.hypot(j[:, 0] - s.pu_xy[0], j[:, 1] - s.pu_xy[1])
    return physics.jammer_interference_at_pu(1.0, d, j[:, 2], **physics.channel_constants(s))
