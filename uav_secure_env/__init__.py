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

#: Safety net for TimeLimit only: the environment terminates itself after its N slots.
MAX_EPISODE_STEPS = 100_000

__all__ = ["DualUAVSecureEnv", "EnvConfig", "Plan", "PlanError", "PlanPolicy", "PlanScore", "Constraint",
           "Scenario", "ScenarioError", "ScenarioRandomizer", "observation_layout", "paper_default", "score_plan",
           "straight_line_plan", "MAX_EPISODE_STEPS", "__version__"]

if "DualUAVSecure-v0" not in registry:
    register(id="DualUAVSecure-v0", entry_point="uav_secure_env.env:DualUAVSecureEnv",
             vector_entry_point="uav_secure_env.vector_env:DualUAVSecureVectorEnv",
             max_episode_steps=MAX_EPISODE_STEPS)
