"""Array namespaces: one formula, evaluated on Python floats or on numpy arrays.

The physics (:mod:`uav_secure_env.physics`) and the action mapping (:mod:`uav_secure_env.actions`)
are written once against a small namespace of elementwise functions. :func:`namespace` picks
``math``-based scalar functions when every argument is a plain number, which is what the single
environment's step uses (a numpy call on a scalar costs about a microsecond, twenty times a
``math`` call), and :mod:`numpy` otherwise (the vector environment, the solver and
:func:`~uav_secure_env.plan.score_plan`). Both give the same value up to floating-point rounding.

The public physics functions check all their arguments, so floats and arrays may be mixed there.
The step functions of :mod:`~uav_secure_env.core` and :mod:`~uav_secure_env.actions` pick the
namespace from their first state argument (the current position, the action entry): pass the state
either as floats or as arrays; constants are floats in both cases.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

__all__ = ["scalar", "namespace", "traced", "any_true", "power", "arctan2", "repeat", "row_sum"]


# Conditionals rather than the builtins max/min, which cost five times more; like numpy's, they
# return a NaN first argument unchanged.
def _maximum(a, b):
    return b if b > a else a


def _minimum(a, b):
    return b if b < a else a


def _where(condition, if_true, if_false):
    return if_true if condition else if_false


def _clip(x, low, high):
    return low if x < low else (high if x > high else x)


def _any(x):
    return bool(x)


# the subset of numpy's elementwise API that the formulas use, on Python floats (a plain namespace:
# attribute lookups on it are faster than on a class)
scalar = SimpleNamespace(exp=math.exp, log1p=math.log1p, sqrt=math.sqrt, arctan2=math.atan2, degrees=math.degrees,
                         maximum=_maximum, minimum=_minimum, where=_where, clip=_clip, any=_any)


_SCALAR_TYPES = frozenset((float, int, bool))


def namespace(*values):
    """``scalar`` when every value is a Python number (or a numpy float64 scalar), :mod:`jax.numpy` when one is a JAX
    array (or a tracer, under ``jit`` or ``vmap``), else :mod:`numpy`."""
    for v in values:
        if type(v) not in _SCALAR_TYPES and not isinstance(v, (float, int)):
            if type(v).__module__.startswith("jax"):  # the first array decides: a step's arrays are all of one kind
                import jax.numpy

                return jax.numpy
            return np
    return scalar


def traced(xp) -> bool:
    """Whether ``xp`` is :mod:`jax.numpy`: a formula may then take no branch on its data (a shortcut that skips a
    ``where`` whose every row takes one side is for numpy and floats only)."""
    return xp is not np and xp is not scalar


def any_true(xp, condition) -> bool:
    """``xp.any(condition)`` as a Python bool where a branch on it is allowed, True under JAX: guards a shortcut
    (``if any_true(xp, over): <the masked computation>``) whose skipped side gives the same values."""
    if xp is scalar:  # a comparison of floats: already a bool
        return condition
    return xp is not np or bool(np.any(condition))


def power(xp, x, exponent: float):
    """``x ** exponent`` for positive ``x``; under JAX as ``exp(exponent * log(x))``, which XLA vectorises on a CPU,
    where its ``pow`` is a scalar library call three times slower (``benchmarks/jax_env.py``; within about
    ``|exponent log x|`` roundings in float64: 2e-15 relative for the channel gains). numpy and floats keep ``**``,
    to the last bit of earlier releases."""
    return xp.exp(exponent * xp.log(x)) if traced(xp) else x ** exponent


#: Cephes' ``atan`` (S. L. Moshier): the rational approximation on [0, 0.66] after the range reduction at
#: tan(3 pi / 8) and 0.66, with the low bits of pi / 2 and pi / 4 added back.
_ATAN_P = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
           -1.228866684490136173410e2, -6.485021904942025371773e1)
_ATAN_Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
           4.853903996359136964868e2, 1.945506571482613964425e2)
_TAN_3PI_8, _PI_2_LOW_BITS = 2.41421356237309504880, 6.123233995736765886130e-17


def arctan2(xp, y, x):
    """``arctan2(y, x)``; under JAX as Cephes' rational ``atan`` of one ratio, branch-free, which XLA vectorises on a
    CPU, where its ``atan2`` is a scalar library call about five times slower (``tests/test_jax_env.py``: within 2 ulp
    of numpy's over the four quadrants; the signed zeros and infinities of IEEE ``atan2`` aside). numpy and floats
    keep their own."""
    if not traced(xp):
        return xp.arctan2(y, x)
    ay, ax = xp.abs(y), xp.abs(x)
    big = ay > _TAN_3PI_8 * ax  # atan(ay / ax) = pi / 2 + atan(-ax / ay)
    mid = ~big & (ay > 0.66 * ax)  # = pi / 4 + atan((ay - ax) / (ay + ax))
    num = xp.where(big, -ax, xp.where(mid, ay - ax, ay))
    den = xp.where(big, ay, xp.where(mid, ay + ax, ax))
    t = num / xp.where(den == 0, 1.0, den)
    z = t * t
    p = (((_ATAN_P[0] * z + _ATAN_P[1]) * z + _ATAN_P[2]) * z + _ATAN_P[3]) * z + _ATAN_P[4]
    q = ((((z + _ATAN_Q[0]) * z + _ATAN_Q[1]) * z + _ATAN_Q[2]) * z + _ATAN_Q[3]) * z + _ATAN_Q[4]
    base = xp.where(big, math.pi / 2, xp.where(mid, math.pi / 4, 0.0))
    low = xp.where(big, _PI_2_LOW_BITS, xp.where(mid, 0.5 * _PI_2_LOW_BITS, 0.0))
    angle = base + ((t * (z * p / q) + t) + low)  # atan(ay / ax), in [0, pi / 2]
    angle = xp.where(x < 0, math.pi - angle, angle)
    return xp.where(y < 0, -angle, angle)


def row_sum(xp, a):
    """``a.sum(axis=-1)``; under JAX as additions of its columns, left to right: XLA's CPU backend gives a reduction
    over a few entries to a library kernel that costs more than the additions."""
    if not traced(xp):
        return a.sum(axis=-1)
    total = a[..., 0]
    for i in range(1, a.shape[-1]):
        total = total + a[..., i]
    return total


def repeat(xp, times: int, body, carry):
    """``carry = body(carry)`` ``times`` times; under JAX as one ``lax.fori_loop``: unrolled, XLA fuses each
    iteration with the ones before it and computes the early ones again in every later one (the budget
    projection's twelve steps cost as much as the rest of a step several times over)."""
    if traced(xp):
        import jax

        return jax.lax.fori_loop(0, times, lambda _, c: body(c), carry)
    for _ in range(times):
        carry = body(carry)
    return carry
