"""uav-secure-env: a dual-UAV secure underlay data-collection benchmark (Gymnasium) on the paper's physics.

Importing the package registers ``DualUAVSecure-v0``::

    import gymnasium as gym
    import uav_secure_env  # noqa: F401
    env = gym.make("DualUAVSecure-v0")
    envs = gym.make_vec("DualUAVSecure-v0", num_envs=1024, vectorization_mode="vector_entry_point")
"""

from gymnasium.envs.registration import register, registry

from .config import EnvConfig
from .env import DualUAVSecureEnv, observation_layout
from .plan import Constraint, Plan, PlanError, PlanScore, score_plan
from .policies import PlanPolicy, straight_line_plan
from .randomizer import ScenarioRandomizer
from .scenario import Scenario, ScenarioError, paper_default

__version__ = "0.1.0"

__all__ = ["DualUAVSecureEnv", "EnvConfig", "Plan", "PlanError", "PlanPolicy", "PlanScore", "Constraint",
           "Scenario", "ScenarioError", "ScenarioRandomizer", "observation_layout", "paper_default", "score_plan",
           "straight_line_plan", "__version__"]

# No max_episode_steps: an episode is the scenario's N slots (``env.unwrapped.scenario.n_slots``), which varies with
# the scenario, and the environment ends it itself (``terminated`` after the N-th slot, the mission's true end).
# A fixed limit could only be wrong: too long for a library that sizes its buffers by it, or, at N slots, a
# ``truncated`` on the last step beside ``terminated`` (Gymnasium's TimeLimit sets both). ``gym.make(...,
# max_episode_steps=M)`` still adds a TimeLimit for whoever wants episodes cut short.
if "DualUAVSecure-v0" not in registry:
    register(id="DualUAVSecure-v0", entry_point="uav_secure_env.env:DualUAVSecureEnv",
             vector_entry_point="uav_secure_env.vector_env:DualUAVSecureVectorEnv", max_episode_steps=None)
