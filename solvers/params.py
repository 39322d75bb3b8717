"""Many named subproblem parameters held in one cvxpy ``Parameter`` vector.

Setting a cvxpy ``Parameter`` validates its value (shape, sign attributes) each time, about
0.2 ms per parameter; the trajectory subproblems have about fifty, refreshed before every solve.
:class:`ParameterPack` gives each name a slice (reshaped as declared) of one parameter vector, so a
solve's SCA point is written into a numpy buffer and handed to cvxpy once. The slices are affine
in the parameter, so the subproblems stay DPP. :meth:`ParameterPack.commit` refuses a point with
a value never set or not finite: a NaN never reaches the solver.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

__all__ = ["ParameterPack", "NonFiniteParameterError"]


class NonFiniteParameterError(ValueError):
    """An SCA point with NaN or infinite values (the block is then skipped, with this as its status)."""


class ParameterPack:
    """Named slices of one parameter vector: ``pack[name]`` is the cvxpy expression, ``pack[name] = value``
    stages a value, :meth:`commit` hands every staged value to cvxpy at once.

    Args:
        shapes: name -> shape (an int for a vector, a tuple for a matrix, ``()`` for a scalar).
        name: the cvxpy parameter's name.
    """

    def __init__(self, shapes: dict[str, int | tuple[int, ...]], name: str):
        self._slices: dict[str, tuple[slice, tuple[int, ...]]] = {}
        offset = 0
        for key, shape in shapes.items():
            shape = (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(int(d) for d in shape)
            size = int(np.prod(shape)) if shape else 1
            self._slices[key] = (slice(offset, offset + size), shape)
            offset += size
        self.parameter = cp.Parameter(offset, name=name)
        self._expr: dict[str, cp.Expression] = {}
        for key, (sl, shape) in self._slices.items():
            if shape == ():
                expr = self.parameter[sl.start]
            elif len(shape) == 1:
                expr = self.parameter[sl]
            else:
                expr = cp.reshape(self.parameter[sl], shape, order="C")
            self._expr[key] = expr
        self._buffer = np.full(offset, np.nan)
        self._staged: set[str] = set()

    def __getitem__(self, key: str) -> cp.Expression:
        return self._expr[key]

    def __setitem__(self, key: str, value) -> None:
        sl, shape = self._slices[key]
        self._buffer[sl] = np.broadcast_to(np.asarray(value, dtype=float), shape).ravel()
        self._staged.add(key)

    def __contains__(self, key: str) -> bool:
        return key in self._slices

    def keys(self):
        return self._slices.keys()

    def value(self, key: str) -> np.ndarray:
        """The committed value of ``key`` (for diagnostics and tests)."""
        sl, shape = self._slices[key]
        return np.asarray(self.parameter.value)[sl].reshape(shape)

    def commit(self) -> None:
        """Hand the staged point to cvxpy; every name must have been set since the last commit."""
        missing = sorted(self._slices.keys() - self._staged)
        self._staged.clear()
        if missing:
            raise ValueError(f"{self.parameter.name()}: no value set for {missing}")
        bad = sorted(k for k, (sl, _) in self._slices.items() if not np.all(np.isfinite(self._buffer[sl])))
        if bad:
            raise NonFiniteParameterError(f"non-finite values in the SCA point ({', '.join(bad)})")
        self.parameter.value = self._buffer.copy()
