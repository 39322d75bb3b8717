"""The searched tour compiled with JAX (issue #24): :func:`~uav_secure_env.tour_search.searched_tour_plan`'s plan
from array programs under ``jit``, for a residual policy's decisions at a fraction of the numpy search's time."""

import importlib.util

if importlib.util.find_spec("jax") is None:  # the core install has no JAX
    raise ImportError("uav_secure_env.compiled_search needs the jax extra (jax is not installed): "
                      "pip install -e '.[jax]'")

from .search import compiled_searched_tour_plan, prepare  # noqa: E402

__all__ = ["compiled_searched_tour_plan", "prepare"]
