"""Grade any policy against BCD in one call: the benchmark's number for an agent from any library (issue #27).

    from uav_secure_env.benchmark import grade

    result = grade(lambda obs: my_actor(obs), suite="val")      # any callable: observation -> action
    print(result)          # my-policy on val: feasible 16/16, mean 93.1 % of BCD, IQM 93.4 % [92.6, 94.1], ...
    result.summary         # the numbers as a dict (what evaluate.py's summary.json holds for a policy)
    grade(model, suite="test", out="runs/grade-test")       # an SB3 model (or anything with predict), a report

``policy`` is one of:

* anything with SB3's ``predict(observation, deterministic=True) -> (action, state)``: an SB3 model, a
  :class:`~agents.agent.TrainedAgent` or :class:`~agents.ensemble.EnsembleAgent`;
* a callable from one observation (a float32 numpy array ``[obs_dim]``) to an action ``[act_dim]`` in [-1, 1]
  (numpy, a list, a torch tensor or a JAX array); with two parameters it is called ``policy(observation, scenario)``;
  with ``batched=True`` it takes ``[1, obs_dim]`` and returns ``[1, act_dim]`` (a vectorised policy as it is);
* :func:`torch_policy` (a torch module or function of tensors), :func:`skrl_policy` (a skrl agent: its mean
  action), :func:`rllib_policy` (an RLlib ``RLModule``: its deterministic action).

A policy plays in ``config`` (an :class:`~uav_secure_env.EnvConfig`; default: the policy's own ``env_config``
attribute where it has one, else the default configuration), one deterministic episode per scenario, and is graded
as ``evaluate.py`` grades: by :func:`~uav_secure_env.score_plan` (the paper's metric) against each scenario's BCD plan
(a suite's shipped result), a ratio only for a feasible plan. ``suite`` is a suite name (``paper``, ``val``,
``test``), a folder of scenario JSONs, a loaded :class:`~uav_secure_env.suites.Suite`, one
:class:`~uav_secure_env.Scenario` or a dict of them. With ``out`` the
report folder of ``evaluate.py`` is written there (``report.md``, ``metrics.json``/``.csv``,
``summary.json``/``.csv``, plans, figures with ``figures=True``). ``python evaluate.py --policy MODULE:NAME --suite
test`` does the same from the command line.

The observation a policy gets is the raw one (``observation_layout``): a policy trained on normalised observations
normalises them itself (the adapters take a ``normalize`` function).
"""

from __future__ import annotations

import inspect
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .actions import action_size
from .config import EnvConfig
from .scenario import Scenario

__all__ = ["Grade", "grade", "grade_where_it_plays", "as_policy", "policy_spec", "reference_spec", "CallablePolicy",
           "torch_policy", "skrl_policy", "rllib_policy", "load_policy_reference"]


class CallablePolicy:
    """A function from observations to actions with SB3's ``predict`` interface (see the module docstring).

    Every action is checked: its shape must be the scenario's ``[act_dim]`` (``[1, act_dim]`` batched) and every
    entry finite, else ValueError naming the policy, the shape and the scenario's K.
    """

    def __init__(self, fn: Callable, *, batched: bool = False, env_config: EnvConfig | None = None,
                 name: str = "policy"):
        if not callable(fn):
            raise TypeError(f"policy {name}: expected a callable or an object with predict(), got {type(fn).__name__}")
        self.fn, self.batched, self.env_config, self.name = fn, batched, env_config, name
        self.with_scenario = _positional_count(fn) >= 2
        self.scenario: Scenario | None = None

    def bind(self, scenario: Scenario) -> "CallablePolicy":
        """This policy for ``scenario`` (what a two-parameter callable is given, and the expected action size)."""
        self.scenario = scenario
        return self

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float32)
        x = obs[None] if self.batched else obs
        out = self.fn(x, self.scenario) if self.with_scenario else self.fn(x)
        action = _to_numpy(out)
        size = None if self.scenario is None else action_size(self.scenario.n_gds)
        want = ((1, size) if self.batched else (size,)) if size is not None else None
        if want is not None and action.shape != want:
            raise ValueError(f"policy {self.name}: returned an action of shape {list(action.shape)}, expected "
                             f"{list(want)} for K = {self.scenario.n_gds} GDs")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"policy {self.name}: returned a non-finite action {action.tolist()}")
        return (action[0] if self.batched else action), state


def _positional_count(fn) -> int:
    """How many positional parameters ``fn`` takes without a default (2 for ``f(obs, scenario)``)."""
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):  # a builtin or C extension: called with the observation only
        return 1
    if any(p.kind is p.VAR_POSITIONAL for p in params):
        return 1
    return sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty for p in params)


def _to_numpy(out) -> np.ndarray:
    """An action as float32 numpy: from numpy, a list, a torch tensor (``detach().cpu()``) or a JAX array."""
    if hasattr(out, "detach"):
        out = out.detach().cpu().numpy()
    return np.asarray(out, dtype=np.float32)


def as_policy(policy, *, batched: bool = False, config: EnvConfig | None = None, name: str = "policy"):
    """``policy`` as something :func:`agents.evaluation.play` plays: itself if it has ``predict``, else a
    :class:`CallablePolicy`. ``config`` (if given) is the configuration it plays in."""
    if any(c.__module__.startswith("torch.nn") and c.__name__ == "Module" for c in type(policy).__mro__):
        policy = torch_policy(policy)  # a torch module takes tensors: the adapter converts
    if hasattr(policy, "predict"):
        if config is None:
            return policy
        return _WithConfig(policy, config)
    return CallablePolicy(policy, batched=batched, env_config=config, name=name)


class _WithConfig:
    """A ``predict`` policy played in a given configuration."""

    def __init__(self, policy, config: EnvConfig):
        self.policy, self.env_config = policy, config

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self.policy.predict(observation, state=state, episode_start=episode_start, deterministic=True)


def torch_policy(module: Callable, normalize: Callable | None = None) -> Callable:
    """A torch module (or function of tensors) from a batch of observations to actions as a policy function:
    ``normalize`` (numpy -> numpy) first, then the module under ``torch.no_grad`` on a ``[1, obs_dim]`` float32
    tensor, e.g. ``torch_policy(agent.actor_mean, normalize)`` for CleanRL's PPO (the Gaussian's mean)."""
    import torch

    def act(obs: np.ndarray) -> np.ndarray:
        x = normalize(obs) if normalize is not None else obs
        with torch.no_grad():
            return module(torch.as_tensor(np.asarray(x), dtype=torch.float32)[None])[0].cpu().numpy()

    return act


def skrl_policy(agent) -> Callable:
    """A skrl agent's deterministic action (its ``mean_actions``, through the agent's own observation
    preprocessor), as skrl's evaluation plays it."""
    import torch

    agent.enable_training_mode(False)

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            _, outputs = agent.act(torch.as_tensor(obs)[None], None, timestep=0, timesteps=0)
        return outputs["mean_actions"][0].cpu().numpy()

    return act


def rllib_policy(module) -> Callable:
    """An RLlib ``RLModule``'s deterministic action (``forward_inference``, the action distribution's
    ``to_deterministic``), clipped to [-1, 1] as the environment's action space."""
    import torch

    dist_cls = module.get_inference_action_dist_cls()

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            out = module.forward_inference({"obs": torch.as_tensor(obs, dtype=torch.float32)[None]})
        action = dist_cls.from_logits(out["action_dist_inputs"]).to_deterministic().sample()[0]
        return np.clip(action.cpu().numpy(), -1.0, 1.0)

    return act


@dataclass(frozen=True)
class Grade:
    """A policy graded on a suite: ``summary`` (feasible count, mean / median / IQM with its bootstrap CI over the
    scenarios / worst % of BCD, as ``evaluate.py``'s ``summary.json``), ``metrics`` (per scenario, as its
    ``metrics.json``) and the report folder (None when none was asked for)."""

    name: str
    suite: str
    summary: dict[str, Any]
    metrics: dict[str, Any]
    out: Path | None

    @property
    def feasible(self) -> int:
        return self.summary["feasible"]

    @property
    def scenarios(self) -> int:
        return self.summary["scenarios"]

    @property
    def mean(self) -> float | None:
        """Mean ratio to BCD of the feasible plans (None if none is feasible)."""
        return self.summary["mean_ratio"]

    @property
    def iqm(self) -> float | None:
        return self.summary["iqm_ratio"]

    def infeasible(self) -> dict[str, str]:
        """Each infeasible scenario's worst violation, in words."""
        from agents.report import worst_violation_text

        return {tag: (worst_violation_text(d["policies"][self.name]) if d["policies"][self.name]["status"] == "ok"
                      else d["policies"][self.name]["message"])
                for tag, d in self.metrics.items() if not d["policies"][self.name]["feasible"]}

    def __str__(self) -> str:
        from agents.report import summary_line

        return summary_line(self.name, self.summary, self.suite)


def _scenarios(suite) -> tuple[str, dict[str, Scenario], dict]:
    if isinstance(suite, Scenario):
        return ("the paper's default scenario" if suite == Scenario.paper_default() else "one scenario",
                {"default" if suite == Scenario.paper_default() else "scenario": suite}, {})
    if isinstance(suite, dict):
        if not suite or not all(isinstance(s, Scenario) for s in suite.values()):
            raise ValueError("suite: a dict must map scenario names to Scenario objects (at least one)")
        return f"{len(suite)} scenario(s)", dict(suite), {}
    from .suites import Suite, load_suite

    if isinstance(suite, Suite):
        return suite.name, suite.scenarios, suite.inputs()
    if not isinstance(suite, (str, os.PathLike)):
        raise ValueError(f"suite: expected a suite name, a folder, a Suite, a Scenario or a dict of scenarios, got "
                         f"{type(suite).__name__}")
    loaded = load_suite(suite)
    return loaded.name, loaded.scenarios, loaded.inputs()


def policy_spec(policy, name: str, description: str, *, batched: bool = False, config: EnvConfig | None = None):
    """``policy`` (any form :func:`as_policy` takes) as the report writer's ``agents.report.PolicySpec`` under
    ``name``: what :func:`grade`, ``evaluate.py --policy`` and the leaderboard's ``add --policy`` report."""
    from agents.report import PolicySpec

    played = as_policy(policy, batched=batched, config=config, name=name)

    def build(scenario: Scenario):
        return (played.bind(scenario) if isinstance(played, CallablePolicy) else played), 0.0

    return PolicySpec(name, build, description=description)


def reference_spec(text: str, name: str | None = None):
    """The policy named by ``MODULE:NAME`` (:func:`load_policy_reference`) as a PolicySpec, named ``name`` or the
    reference itself."""
    return policy_spec(load_policy_reference(text), name or text, f"--policy {text}")


def grade(policy, suite="test", *, name: str = "policy", out: str | os.PathLike | None = None,
          config: EnvConfig | None = None, batched: bool = False, seed: int = 0, figures: bool = False) -> Grade:
    """Play ``policy`` on every scenario of ``suite`` and grade it against BCD (see the module docstring)."""
    from agents.report import summarize_policies, write_report

    if name == "bcd":
        raise ValueError("name: 'bcd' is the reference's name in the report; give the policy another one")
    label, scenarios, inputs = _scenarios(suite)
    spec = policy_spec(policy, name, f"a policy graded through uav_secure_env.benchmark.grade "
                                     f"({type(policy).__name__})", batched=batched, config=config)
    if out is None:
        with tempfile.TemporaryDirectory() as tmp:
            metrics = write_report(Path(tmp) / "report", scenarios, [spec], seed=seed, figures=False, inputs=inputs)
    else:
        metrics = write_report(out, scenarios, [spec], seed=seed, figures=figures, inputs=inputs)
    return Grade(name, label, summarize_policies(metrics)[name], metrics, None if out is None else Path(out))


def grade_where_it_plays(policy, trained_on: Scenario, where, *, name: str = "policy",
                         config: EnvConfig | None = None, verbose: bool = True) -> dict[str, Grade]:
    """Grade ``policy`` on each of ``where`` and print one line each unless not ``verbose`` (the examples' last step):
    ``"scenario"`` is ``trained_on``, anything else a suite name or folder; a suite whose K is not ``trained_on``'s is
    skipped with a note (the policy's observation has that K's size)."""
    from .suites import load_suite

    grades = {}
    for target in where:
        suite = trained_on if target == "scenario" else load_suite(target)
        ks = {trained_on.n_gds} if target == "scenario" else {s.n_gds for s in suite.scenarios.values()}
        if ks != {trained_on.n_gds}:
            if verbose:
                print(f"grade on {target}: skipped (its scenarios have K = {sorted(ks)} GDs, the policy "
                      f"{trained_on.n_gds})")
            continue
        grades[target] = grade(policy, suite, name=name, config=config)
        if verbose:
            print(f"grade: {grades[target]}", flush=True)
    return grades


def load_policy_reference(text: str):
    """``MODULE:NAME`` or ``path/to/file.py:NAME`` (``evaluate.py --policy``): the object named there; a callable
    with no required parameter is a factory and is called. Importing the module runs its code: it is yours."""
    import importlib
    import importlib.util
    import sys

    module_name, sep, attr = text.rpartition(":")
    if not sep or not module_name or not attr.isidentifier():
        raise ValueError(f"--policy {text}: expected MODULE:NAME or FILE.py:NAME (a policy, or a function with no "
                         "arguments that returns one)")
    if module_name.endswith(".py"):
        path = Path(module_name)
        if not path.is_file():
            raise ValueError(f"--policy {text}: {path} is not a file")
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules.setdefault(path.stem, module)
        spec.loader.exec_module(module)
    else:
        if os.getcwd() not in sys.path:
            sys.path.insert(0, os.getcwd())
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            raise ValueError(f"--policy {text}: cannot import {module_name} ({exc}); run from the folder that holds "
                             "it or give FILE.py:NAME") from None
    if not hasattr(module, attr):
        raise ValueError(f"--policy {text}: {module_name} has no {attr}")
    obj = getattr(module, attr)
    if inspect.isclass(obj) or (callable(obj) and not hasattr(obj, "predict") and _positional_count(obj) == 0):
        if _positional_count(obj) != 0:
            raise ValueError(f"--policy {text}: {attr} is a class whose constructor needs arguments; name an "
                             "instance or a function with no arguments that returns one")
        obj = obj()
    if not hasattr(obj, "predict") and not callable(obj):
        raise ValueError(f"--policy {text}: {attr} is neither a policy (predict() or a callable) nor a function "
                         f"returning one")
    return obj
