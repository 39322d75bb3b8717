"""An ensemble of trained agents that plays the mean of their deterministic actions (``models/ppo-general``).

PPO runs of one configuration that differ only in their seed settle in different corrections; averaging their
deterministic actions cancels part of each one's own errors. Over the scenario distribution (issue #13) the mean
of four seeds' actions graded above each of its members on the ``val`` suite, where the selection is made
(``benchmarks/RESULTS.md``, session 7).

An ensemble folder holds ``ensemble.json``::

    {"members": ["seed0", "seed1", "seed2"], "combine": "mean"}

and its members, agent folders as ``train.py`` saves them (paths relative to the ensemble folder). Every
member must play in the same environment configuration (``settings.env_config``) and for the same K; each
normalises the observation with its own statistics. :class:`EnsembleAgent` computes the members' deterministic
actions in one batched forward pass: their layers stacked (``torch.baddbmm``, one matrix product for all members
per layer), each member's mean clipped to the action bounds as SB3's ``predict`` clips it, then averaged. Members
with the GD-set network (:mod:`agents.gd_set`, padded to one ``k_max``; the ensemble plays any K up to it) batch the
same way in float32 numpy (:class:`~agents.gd_set.StackedSetActors`, whichever backend: torch's products cost more
at one observation): the observation padded once, normalised with each member's statistics, each member's mean
clipped to [-1, 1] as its ``mean_action`` clips it. Either way the result equals the mean of the members' own
:meth:`TrainedAgent.predict` to float32 rounding (another summation order), which ``tests/test_ensemble.py`` checks.

    python -m agents.ensemble runs/ppo-general-ensemble runs/ppo-general-seeds/ppo-general-seed{0,1,2,3,4}/best

writes such a folder from five runs' ``best/`` (``models/ppo-general`` was written so, from the README's five seeds).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from uav_secure_env import EnvConfig
from uav_secure_env.actions import action_size
from uav_secure_env.cli import ArgumentParser, path_arg
from uav_secure_env.outputs import written_whole
from uav_secure_env.scenario import atomic_write_text

from .agent import (MODEL_FILE, NORMALIZATION_FILE, SCENARIO_FILE, SETTINGS_FILE, VECNORMALIZE_FILE, AgentError,
                    TrainedAgent, agent_source, read_json)
from .fast_policy import BACKENDS, FastPolicy
from .gd_set import StackedSetActors
from .weights import POLICY_SPEC_FILE, POLICY_WEIGHTS_FILE

__all__ = ["ENSEMBLE_FILE", "EnsembleAgent", "is_ensemble", "load_agent", "save_ensemble"]

ENSEMBLE_FILE = "ensemble.json"
#: the member files an ensemble's copy of an agent folder keeps (what playing and resuming it need)
_MEMBER_FILES = (MODEL_FILE, NORMALIZATION_FILE, VECNORMALIZE_FILE, SCENARIO_FILE, SETTINGS_FILE, POLICY_WEIGHTS_FILE,
                 POLICY_SPEC_FILE)
#: a padded GD's entries, which a GD-set ensemble's gather takes from one past the observation's end
_PAD = np.zeros(1, dtype=np.float32)


def is_ensemble(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` is an ensemble folder (it holds ``ensemble.json``)."""
    return (Path(folder) / ENSEMBLE_FILE).is_file()


def load_agent(folder: str | os.PathLike, trust_pickle: bool = False) -> "TrainedAgent | EnsembleAgent":
    """The agent saved in ``folder``: an :class:`EnsembleAgent` where it holds ``ensemble.json``, else a
    :class:`~agents.agent.TrainedAgent`; a missing or damaged file raises :class:`AgentError` naming it. Weights-only
    files are read, never a pickle, unless ``trust_pickle`` (see :meth:`TrainedAgent.load`)."""
    if is_ensemble(folder):
        return EnsembleAgent.load(folder, trust_pickle)
    return TrainedAgent.load(folder, trust_pickle)


class EnsembleAgent:
    """Plays the mean of its members' deterministic actions, SB3's ``predict`` interface (see the module docstring).

    ``settings`` are the first member's, with ``members`` (each member's settings) and ``num_timesteps`` (the
    members' steps together) added; ``scenario`` is the first member's (its K is every member's).
    """

    def __init__(self, members: list[TrainedAgent], folder: Path | None = None, backend: str = "torch"):
        if backend not in BACKENDS:
            raise ValueError(f"ensemble backend: must be one of {BACKENDS}, got {backend!r}")
        self.backend = backend
        if len(members) < 1:
            raise AgentError("ensemble: needs at least one member")
        first = members[0]
        for i, m in enumerate(members[1:], 1):
            if m.k_max != first.k_max:
                raise AgentError(f"ensemble member {i}: padded to k_max = {m.k_max} GDs, member 0 to {first.k_max}")
            if m.scenario.n_gds != first.scenario.n_gds:
                raise AgentError(f"ensemble member {i}: trained for K = {m.scenario.n_gds}, member 0 for K = "
                                 f"{first.scenario.n_gds}")
            if (m.env_config or EnvConfig()) != (first.env_config or EnvConfig()):
                raise AgentError(f"ensemble member {i}: trained in another environment configuration than member 0 "
                                 f"({m.env_config} against {first.env_config}); the members must play in one")
            if m.settings.get("algo") != first.settings.get("algo"):
                raise AgentError(f"ensemble member {i}: a {m.settings.get('algo')} agent, member 0 a "
                                 f"{first.settings.get('algo')} one")
        self.members, self.folder, self.scenario = list(members), folder, first.scenario
        steps = [m.settings.get("num_timesteps") for m in members]
        self.settings: dict[str, Any] = {**first.settings, "members": [m.settings for m in members],
                                         "num_timesteps": sum(steps) if all(isinstance(s, int) for s in steps)
                                         else None}
        self._stack: tuple | None = None
        self._sources: dict[int, tuple[np.ndarray, int]] = {}  # GD-set members: observation size -> _set_source's

    @classmethod
    def load(cls, folder: str | os.PathLike, trust_pickle: bool = False) -> "EnsembleAgent":
        """Load an ensemble folder (``ensemble.json`` and its members, weights-only unless ``trust_pickle``); errors
        name the file or member."""
        folder = Path(folder)
        spec = read_json(folder / ENSEMBLE_FILE, "ensemble", AgentError)
        names = spec.get("members") if isinstance(spec, dict) else None
        if not isinstance(names, list) or not names or not all(isinstance(n, str) and n.strip() for n in names):
            raise AgentError(f"ensemble file {folder / ENSEMBLE_FILE}: members must be a non-empty list of member "
                             f"folder names, got {names!r}")
        if spec.get("combine", "mean") != "mean":
            raise AgentError(f"ensemble file {folder / ENSEMBLE_FILE}: combine must be \"mean\", got "
                             f"{spec.get('combine')!r}")
        if len(set(names)) != len(names):
            raise AgentError(f"ensemble file {folder / ENSEMBLE_FILE}: a member is listed twice in {names}")
        return cls([TrainedAgent.load(folder / name, trust_pickle) for name in names], folder)

    @property
    def env_config(self) -> EnvConfig | None:
        """The environment configuration every member was trained in (and the ensemble plays in)."""
        return self.members[0].env_config

    def _stacked(self) -> tuple:
        """The members' networks stacked for one pass (:meth:`_stacked_mlps` or :meth:`_stacked_sets`)."""
        return self._stacked_sets() if self.k_max is not None else self._stacked_mlps()

    def _stacked_mlps(self) -> tuple:
        """The MLP members' layers stacked: ``[(W [M, in, out], b [M, 1, out], activation)]`` (torch tensors or numpy
        arrays, :attr:`backend`), their observation normalisation (:meth:`_normalisation`), action bounds and
        observation shape."""
        fast = [FastPolicy(m.model, self.backend) for m in self.members]
        if any(f.algo != "ppo" for f in fast):
            raise AgentError("ensemble: only PPO members are batched (SAC's squashed actions are not)")
        if len({len(f._views) for f in fast}) != 1:
            raise AgentError("ensemble: the members' networks differ in depth")
        layers = []
        for views in zip(*(f._views for f in fast)):
            acts = {act for _, _, act in views}
            if len(acts) != 1:
                raise AgentError("ensemble: the members' networks differ in their activations")
            shapes = {tuple(w.shape) for w, _, _ in views}
            if len(shapes) != 1:
                raise AgentError(f"ensemble: the members' networks differ in their layer sizes ({sorted(shapes)})")
            if self.backend == "torch":
                layers.append((torch.stack([w for w, _, _ in views]).contiguous(),
                               torch.stack([b for _, b, _ in views]).unsqueeze(1).contiguous(), acts.pop()))
            else:
                layers.append((np.ascontiguousarray(np.stack([w for w, _, _ in views])),
                               np.stack([b for _, b, _ in views])[:, None, :], acts.pop()))
        norm = self._normalisation(np.arange(fast[0]._n_obs))
        return layers, norm, (fast[0]._low, fast[0]._high), fast[0]._obs_shape

    def _stacked_sets(self) -> tuple:
        """The GD-set members' actors stacked (:class:`~agents.gd_set.StackedSetActors`) and their observation
        normalisation of the entries it takes (:meth:`_normalisation`)."""
        try:
            actors = StackedSetActors([m.model.policy for m in self.members])
        except ValueError as exc:
            raise AgentError(f"ensemble: {exc}") from exc
        return actors, self._normalisation(actors.inputs)

    def _normalisation(self, entries: np.ndarray) -> tuple[np.ndarray, ...]:
        """The members' normalisation of the observation's ``entries``: ``(mean, std, low, high)``, each ``[M, D]``
        (low and high the clip, at the full shape: numpy's broadcasting costs more than the arithmetic here)."""
        d = len(entries)
        mean = np.stack([m._norm[0][entries] if m._norm else np.zeros(d) for m in self.members])
        std = np.stack([m._norm[1][entries] if m._norm else np.ones(d) for m in self.members])
        clip = np.array([[m._norm[2] if m._norm else np.inf] for m in self.members]) * np.ones(d)
        return mean, std, -clip, clip

    @property
    def k_max(self) -> int | None:
        """The GDs every member is padded to (GD-set members, :mod:`agents.gd_set`), or None."""
        return self.members[0].k_max

    def plays(self, n_gds: int) -> bool:
        """Whether the ensemble plays scenarios of ``n_gds`` GDs (its members' K, or any up to their ``k_max``)."""
        return self.members[0].plays(n_gds)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """The mean of the members' deterministic actions for one observation (``[obs_dim]`` -> ``[act_dim]``)."""
        if not deterministic:
            raise ValueError("EnsembleAgent.predict: only deterministic actions (the mean of the members')")
        if self._stack is None:
            self._stack = self._stacked()
        obs = np.asarray(observation, dtype=np.float32)
        actions = self._set_actions(obs) if self.k_max is not None else self._mlp_actions(obs)
        # the mean as ndarray.mean computes it (a float64 sum, then the division), without its wrapper's cost
        return (np.add.reduce(actions, axis=0, dtype=np.float64) / len(actions)).astype(np.float32), state

    def _mlp_actions(self, obs: np.ndarray) -> np.ndarray:
        """Each MLP member's deterministic action ``[M, act_dim]``, clipped as its predict clips it."""
        layers, norm, (low, high), shape = self._stack
        if obs.shape != shape:
            raise ValueError(f"EnsembleAgent.predict: expected one observation of shape {shape}, got {obs.shape}")
        x = _normalised(obs, *norm)
        if self.backend == "torch":
            h = torch.from_numpy(x).unsqueeze(1)  # [M, 1, D]
            for w, b, act in layers:
                h = torch.baddbmm(b, h, w)
                if act is not None:
                    act(h)
            h = h.numpy()
        else:
            h = x[:, None, :]
            for w, b, act in layers:
                h = np.matmul(h, w)
                h += b
                if act is not None:
                    act(h, out=h)
        return np.minimum(np.maximum(h[:, 0, :], low), high)

    def _set_actions(self, obs: np.ndarray) -> np.ndarray:
        """Each GD-set member's deterministic action ``[M, act_dim]`` of an observation of any K up to ``k_max``:
        padded once (the entries the stacked actors take gathered from it, a padded GD's zeros as each member's
        predict pads), then normalised with each member's statistics."""
        if obs.ndim != 1:
            raise ValueError(f"EnsembleAgent.predict: expected one observation, got shape {obs.shape}")
        source, n_gds = self._set_source(obs.shape[0])
        actors, norm = self._stack
        return actors(_normalised(np.concatenate((obs, _PAD))[source], *norm), n_gds)

    def _set_source(self, size: int) -> tuple[np.ndarray, int]:
        """For an observation of ``size`` entries: where each entry the stacked actors take comes from in it (``size``,
        one past its end: a padded GD's zero) and its GDs, made once per K (as the members' padding)."""
        if size not in self._sources:
            inputs = self._stack[0].inputs
            padding = self.members[0]._padding(size)
            if padding is None:  # k_max GDs
                self._sources[size] = (inputs, self.k_max)
            else:
                padded_size, into, own = padding
                source = np.full(padded_size, size)
                source[into] = np.arange(size)
                self._sources[size] = (source[inputs], len(own) - action_size(0))
        return self._sources[size]

    def warm_up(self, observation) -> None:
        """One untimed call (stacks the members' layers, makes the padding of the observation's K and runs the
        first batched products)."""
        self.predict(observation)


def save_ensemble(folder: str | os.PathLike, members: list[str | os.PathLike],
                  names: list[str] | None = None) -> Path:
    """Write an ensemble folder: a copy of each member agent folder (``names``, default ``seed<S>`` from each
    member's settings, else ``member<i>``) and ``ensemble.json``.

    The members must be distinct agents (no folder given twice, no two with the same weights) that an ensemble
    can batch (one K, one environment configuration, layers of the same sizes). The folder is written whole
    (:func:`uav_secure_env.outputs.written_whole`): it is never one of the members or holds one, it replaces an
    earlier ensemble there only once it is complete and loaded back with its layers stacked, and it never replaces
    another kind of output.
    """
    folder, paths = Path(folder), [Path(m) for m in members]
    sources = [agent_source(m) for m in paths]
    seen: dict[str, Path] = {}
    for member, src in zip(paths, sources):
        weights = src / POLICY_WEIGHTS_FILE if (src / POLICY_WEIGHTS_FILE).is_file() else src / MODEL_FILE
        digest = hashlib.sha256(weights.read_bytes()).hexdigest()
        if digest in seen:
            same = "is given twice" if seen[digest].resolve() == member.resolve() else f"is the same agent as " \
                f"{seen[digest]} (the same {weights.name})"
            raise AgentError(f"ensemble member {member}: {same}; each member plays once")
        seen[digest] = member
    agents = [TrainedAgent.load(m) for m in paths]
    EnsembleAgent(agents)._stacked()  # the members are compatible, their layers too
    if names is None:
        seeds = [a.settings.get("seed") for a in agents]
        names = [f"seed{s}" for s in seeds] if len(set(seeds)) == len(seeds) and None not in seeds else \
            [f"member{i}" for i in range(len(agents))]
    with written_whole(folder, "ensemble", inputs={f"member {m}": m for m in paths}) as tmp:
        for src, name in zip(sources, names):
            (tmp / name).mkdir()
            for file in _MEMBER_FILES:
                if (src / file).is_file():
                    shutil.copyfile(src / file, tmp / name / file)
        atomic_write_text(tmp / ENSEMBLE_FILE, json.dumps({"members": names, "combine": "mean",
                                                           "sources": [str(m) for m in paths]}, indent=2) + "\n")
        EnsembleAgent.load(tmp)._stacked()  # loaded back as a check
    return folder


def _normalised(obs: np.ndarray, mean: np.ndarray, std: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Each member's normalisation of ``obs`` (``[D]`` -> ``[M, D]``): in float64 as ``TrainedAgent.normalize``,
    then float32 as the network takes it (np.clip spelled out: its wrapper costs more)."""
    x = obs - mean
    x /= std
    np.maximum(x, low, out=x)
    return np.minimum(x, high, out=x).astype(np.float32)


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m agents.ensemble", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=path_arg, help="the ensemble folder to write (not one of the members)")
    parser.add_argument("members", type=path_arg, nargs="+", help="agent folders (e.g. each seed's best/)")
    args = parser.parse_args(argv)
    folder = save_ensemble(args.out, args.members)
    print(f"wrote {folder / ENSEMBLE_FILE} with {len(args.members)} members")
    return 0


if __name__ == "__main__":
    from uav_secure_env.cli import run_cli

    run_cli(lambda: main(sys.argv[1:]))
