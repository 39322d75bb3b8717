"""Logarithmic-unit conversions: the one place where dB and dBm become SI.

Table III of the paper quotes the noise power in dBm, the reference gain rho_0, the NLoS attenuation
mu and the interference threshold Gamma in dB. The :class:`~uav_secure_env.scenario.Scenario` stores
every one of them as a linear SI value (watts or a plain power ratio); these helpers are the only
conversions, used by ``Scenario.paper_default()`` and by the ``*_db`` aliases of ``Scenario.replace``.
"""

from __future__ import annotations

import math

__all__ = ["db_to_linear", "linear_to_db", "dbm_to_watt", "watt_to_dbm", "dbw_to_watt", "watt_to_dbw"]


def db_to_linear(value_db: float) -> float:
    """Power ratio of ``value_db`` decibels: ``10 ** (value_db / 10)``."""
    return 10.0 ** (float(value_db) / 10.0)


def linear_to_db(ratio: float) -> float:
    """Decibels of a positive power ratio: ``10 log10(ratio)``."""
    if not ratio > 0.0:
        raise ValueError(f"ratio: must be > 0 to express in dB; got {ratio!r}")
    return 10.0 * math.log10(ratio)


def dbm_to_watt(value_dbm: float) -> float:
    """Watts of ``value_dbm`` dBm (0 dBm = 1 mW)."""
    return db_to_linear(value_dbm) * 1e-3


def watt_to_dbm(watt: float) -> float:
    """dBm of a positive power in watts."""
    return linear_to_db(watt / 1e-3)


def dbw_to_watt(value_dbw: float) -> float:
    """Watts of ``value_dbw`` dBW (0 dBW = 1 W); Gamma of Table III is in dBW."""
    return db_to_linear(value_dbw)


def watt_to_dbw(watt: float) -> float:
    """dBW of a positive power in watts."""
    return linear_to_db(watt)
