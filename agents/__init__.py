"""Reinforcement-learning agents (PPO, SAC via Stable-Baselines3) for ``DualUAVSecure-v0``.

``train.py`` trains them; a saved agent is a folder (the weights-only policy of :mod:`agents.weights`, its
normalisation, scenario and settings, and SB3's ``model.zip`` for resuming) that :class:`TrainedAgent` loads without
unpickling anything and plays with SB3's ``predict`` interface (its deterministic actions
through :class:`FastPolicy`, bit for bit SB3's, several times faster). An ensemble folder (``ensemble.json`` and
its member folders, :mod:`agents.ensemble`) plays the mean of its members' actions; :func:`load_agent` loads
either kind.
"""

from .agent import AgentError, TrainedAgent, save_agent
from .config import ALGORITHMS, PPOConfig, SACConfig, config_for
from .evaluation import Episode, play
from .fast_policy import FastPolicy
from .factory import VECTORIZATIONS, make_env, make_vec_env
from .sb3_vector import SB3VectorEnv

__all__ = ["ALGORITHMS", "AgentError", "EnsembleAgent", "Episode", "FastPolicy", "PPOConfig", "SACConfig", "SB3VectorEnv",
           "TrainedAgent", "VECTORIZATIONS", "config_for", "load_agent", "make_env", "make_vec_env", "play", "save_agent"]


def __getattr__(name: str):
    """``EnsembleAgent`` and ``load_agent`` load :mod:`agents.ensemble` when first asked for, so that ``python -m
    agents.ensemble`` runs a module the package has not imported already (runpy warns otherwise)."""
    if name in ("EnsembleAgent", "load_agent"):
        from . import ensemble

        return getattr(ensemble, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
