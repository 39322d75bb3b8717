"""The deterministic action of a trained SB3 policy without SB3's ``predict`` machinery (issue #13's decision time).

``model.predict(obs, deterministic=True)`` costs about 0.2-0.4 ms per call, almost all of it SB3's and torch's
bookkeeping around a forward pass of a few microseconds (eval mode, shape checks, tensor conversion, building
a ``torch.distributions.Normal`` whose mean is then taken). :class:`FastPolicy` computes the same action from
the same layers, read from the policy once:

* PPO / A2C, ``ActorCriticPolicy`` (``MlpPolicy``), Gaussian actions: the layers of
  ``mlp_extractor.policy_net`` (``Linear`` + the policy's activation), then ``action_net``; the deterministic
  action is the Gaussian's mean, clipped to the action space's bounds as ``BasePolicy.predict`` does.
* SAC, ``SACPolicy`` (``MlpPolicy``): ``actor.latent_pi``, then ``actor.mu``; the deterministic action is
  ``tanh`` of the mean, un-scaled from [-1, 1] to the action space's bounds as ``BasePolicy.predict`` does.

Two backends compute it:

* ``"torch"`` (the default): the policy's own weights through the same torch kernels as its modules run
  (``addmm`` as ``nn.Linear`` does, ``tanh`` / ``relu``) on the same shapes as SB3, without SB3's and the
  modules' wrapping: equal bit for bit to ``model.predict(obs, deterministic=True)`` (same process, same torch
  build and threads), about 10-15 µs per call for 64x64 layers.
* ``"numpy"``: a float32 numpy forward pass (numpy's BLAS instead of torch's), about 6-10 µs per call.
  The same function in float32, but with another summation order: its actions differ from torch's by
  float32 rounding (at most a few 1e-7 on actions in [-1, 1]), which an episode carries into its plan (about
  1e-5 m over a 40-slot episode of ``models/ppo``). Use it where those last digits do not matter.

Both hold views of the weights that share the parameters' memory (detached tensors, or numpy arrays), which
SB3's optimisers update in place, and check on every call (under 1 µs) that each layer still has the same
parameter tensors and storage, making new views otherwise: a :class:`FastPolicy` of a model that is still
training plays the weights the model has at the call, never stale ones.

Anything else raises :class:`UnsupportedPolicyError` when the :class:`FastPolicy` is built, naming what is
not supported; nothing is approximated: a policy class other than exactly these two (``CnnPolicy``,
``MultiInputPolicy``, recurrent or custom subclasses, TD3/DDPG/DQN), a features extractor other than
``FlattenExtractor``, an activation other than ``Tanh`` or ``ReLU``, a network layer other than ``Linear``
and those activations, ``use_sde``, a non-Box or multi-dimensional observation space, a non-Box action space,
weights that are not float32 on the CPU. :class:`agents.agent.TrainedAgent` then falls back to SB3's
``predict`` (with a warning saying why).
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.distributions import DiagGaussianDistribution, SquashedDiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor, MlpExtractor
from stable_baselines3.sac.policies import Actor, SACPolicy
from torch import nn

__all__ = ["BACKENDS", "FastPolicy", "UnsupportedPolicyError"]

BACKENDS = ("torch", "numpy")


class UnsupportedPolicyError(ValueError):
    """A policy whose deterministic action :class:`FastPolicy` does not compute (the message says why)."""


def _np_relu(x: np.ndarray, out: np.ndarray) -> np.ndarray:
    return np.maximum(x, np.float32(0.0), out=out)


#: activation module class -> (numpy function with ``out=``, in-place torch function): what its forward computes
_ACTIVATIONS = {nn.Tanh: (np.tanh, torch.tanh_), nn.ReLU: (_np_relu, torch.relu_)}


class FastPolicy:
    """``FastPolicy(model)(obs)`` is ``model.predict(obs, deterministic=True)[0]`` (see the module docstring).

    ``model`` is an SB3 PPO, A2C or SAC model or its ``policy``. A call takes one observation ``[obs_dim]``
    and returns ``[act_dim]``, or a batch ``[B, obs_dim]`` and returns ``[B, act_dim]``, float32 like SB3
    (a float64 observation is rounded to float32 first, as SB3's preprocessing does); another shape raises
    ValueError with SB3's message. A NaN in the Gaussian mean raises ValueError, as torch's ``Normal`` does
    inside SB3's ``predict``.
    """

    def __init__(self, model, backend: str = "torch"):
        if backend not in BACKENDS:
            raise ValueError(f"FastPolicy: backend must be one of {BACKENDS}, got {backend!r}")
        self.policy = policy = getattr(model, "policy", model)
        self.backend = backend
        self.algo, self._hidden, self._head, self._squash = _layers(policy)
        obs_space, act_space = policy.observation_space, policy.action_space
        if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1:
            raise UnsupportedPolicyError(f"FastPolicy: observation space {obs_space}: only a 1-D Box is supported")
        if not isinstance(act_space, spaces.Box):
            raise UnsupportedPolicyError(f"FastPolicy: action space {act_space}: only a Box is supported")
        # the tanh squashing of SAC's Gaussian is part of the network here; BasePolicy.predict then un-scales
        # (squash_output) or clips: the same post-processing, on the same numpy arrays, as SB3's
        if policy.squash_output != (self.algo == "sac"):
            raise UnsupportedPolicyError(f"FastPolicy: a {type(policy).__name__} with squash_output="
                                         f"{policy.squash_output} is not supported")
        self._obs_shape, self._act_shape = obs_space.shape, act_space.shape
        self._n_obs = int(obs_space.shape[0])
        self._low, self._high = act_space.low, act_space.high
        self._bind_views()

    def __repr__(self) -> str:
        sizes = [lin.in_features for lin, _ in self._hidden] + [self._head.in_features, self._head.out_features]
        acts = sorted({act.__name__ for _, act in self._hidden})
        return (f"FastPolicy({self.algo}, {self.backend}, layers {'-'.join(map(str, sizes))}"
                f"{', ' + '/'.join(acts) if acts else ''})")

    # --- the two backends -------------------------------------------------------------------------------
    def _bind_views(self) -> None:
        """Views of the weights that share the parameters' memory (in-place optimiser steps show through
        them): detached tensors for the torch backend, numpy arrays for the numpy one."""
        layers = self._hidden + [(self._head, None)]
        for lin, _ in layers:  # checked again whenever a parameter is replaced (``policy.double()``, say)
            for name, p in (("weight", lin.weight), ("bias", lin.bias)):
                if p is None or p.dtype != torch.float32 or p.device.type != "cpu":
                    what = "no bias" if p is None else f"{p.dtype} on {p.device}"
                    raise UnsupportedPolicyError(f"FastPolicy: a Linear layer {name} with {what}: only float32 "
                                                 "weights and biases on the CPU are supported")
        # each Linear's own parameter dict (read without nn.Module.__getattr__, which costs 0.3 µs a lookup)
        self._bound = [(lin._parameters, lin.weight, lin.bias, lin.weight.data_ptr(), lin.bias.data_ptr())
                       for lin, _ in layers]
        if self.backend == "torch":
            self._views = [(lin.weight.detach().t(), lin.bias.detach(),
                            None if act is None else _ACTIVATIONS[act][1]) for lin, act in layers]
        else:
            self._views = [(lin.weight.detach().numpy().T, lin.bias.detach().numpy(),
                            None if act is None else _ACTIVATIONS[act][0]) for lin, act in layers]

    def _views_current(self) -> bool:
        """Whether every layer still has the parameter tensors, and storage, the views were made from."""
        for params, w, b, pw, pb in self._bound:
            if params["weight"] is not w or params["bias"] is not b or w.data_ptr() != pw or b.data_ptr() != pb:
                return False
        return True

    def _mean_torch(self, x: np.ndarray) -> np.ndarray:
        # what the modules' forward runs, without their dispatch: nn.Linear on a 2-D input is
        # addmm(bias, input, weight.t()); nn.Tanh / nn.ReLU the same kernels as tanh_ / relu_, here in place on
        # addmm's fresh output. The views are detached: no autograd graph, without a no_grad context.
        h = torch.from_numpy(x)
        for w_t, b, act in self._views:
            h = torch.addmm(b, h, w_t)
            if act is not None:
                act(h)
        if self._squash:
            h.tanh_()
        return h.numpy()

    def _mean_numpy(self, x: np.ndarray) -> np.ndarray:
        h = x
        for w_t, b, act in self._views:
            h = h @ w_t
            h += b
            if act is not None:
                act(h, out=h)
        if self._squash:
            np.tanh(h, out=h)
        return h

    # --- a call: SB3's BasePolicy.predict without its machinery ----------------------------------------
    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        if obs.shape == self._obs_shape:
            vectorized = False
        elif obs.shape[1:] == self._obs_shape:
            vectorized = True
        else:  # SB3's is_vectorized_box_observation
            raise ValueError(f"Error: Unexpected observation shape {obs.shape} for Box environment, please use "
                             f"{self._obs_shape} or (n_env, {', '.join(map(str, self._obs_shape))}) for the "
                             "observation shape.")
        x = np.array(obs.reshape(-1, self._n_obs))  # a fresh C-ordered copy, as SB3's obs_to_tensor makes
        if not self._views_current():
            self._bind_views()
        out = self._mean_torch(x) if self.backend == "torch" else self._mean_numpy(x)
        if np.isnan(out).any():  # SB3 builds a Normal from the mean, whose argument check rejects a NaN
            raise ValueError("FastPolicy: the policy's action mean has a NaN (SB3's predict raises here too): "
                             "a NaN or infinite observation, or diverged weights")
        actions = out.reshape((-1, *self._act_shape))
        if self._squash:
            actions = self._low + (0.5 * (actions + 1.0) * (self._high - self._low))  # BasePolicy.unscale_action
        else:  # BasePolicy.predict's np.clip, which is maximum then minimum for a mean without NaN; in place
            np.maximum(actions, self._low, out=actions)
            np.minimum(actions, self._high, out=actions)
        return actions if vectorized else actions.squeeze(axis=0)


def _layers(policy) -> tuple[str, list, nn.Linear, bool]:
    """``(algo, [(Linear, activation class)], head Linear, tanh-squashed)`` of a supported policy, or raise."""
    if type(policy) is ActorCriticPolicy:  # PPO's and A2C's MlpPolicy; subclasses may compute something else
        _check_sampling(policy, DiagGaussianDistribution, "action distribution", " (continuous actions)",
                        policy.pi_features_extractor)
        if type(policy.mlp_extractor) is not MlpExtractor:
            raise UnsupportedPolicyError(f"FastPolicy: mlp_extractor {type(policy.mlp_extractor).__name__}: only "
                                         "SB3's MlpExtractor is supported")
        return "ppo", _mlp(policy.mlp_extractor.policy_net, "mlp_extractor.policy_net"), \
            _linear(policy.action_net, "action_net"), False
    if type(policy) is SACPolicy:  # SAC's MlpPolicy
        actor = policy.actor
        if type(actor) is not Actor:
            raise UnsupportedPolicyError(f"FastPolicy: SAC actor {type(actor).__name__}: only SB3's Actor is "
                                         "supported")
        _check_sampling(actor, SquashedDiagGaussianDistribution, "SAC action distribution", "",
                        actor.features_extractor)
        return "sac", _mlp(actor.latent_pi, "actor.latent_pi"), _linear(actor.mu, "actor.mu"), True
    raise UnsupportedPolicyError(f"FastPolicy: policy class {type(policy).__module__}.{type(policy).__name__}: "
                                 "only the MlpPolicy of PPO/A2C (ActorCriticPolicy) and of SAC (SACPolicy) is "
                                 "supported")


def _check_sampling(owner, distribution: type, what: str, note: str, extractor) -> None:
    """The deterministic action of ``owner`` (a policy or SAC's actor) is the mean of ``distribution``, without
    gSDE, on the observation as a FlattenExtractor passes it; raise otherwise."""
    if owner.use_sde:
        raise UnsupportedPolicyError("FastPolicy: use_sde=True (gSDE) is not supported")
    if type(owner.action_dist) is not distribution:
        raise UnsupportedPolicyError(f"FastPolicy: {what} {type(owner.action_dist).__name__}: only "
                                     f"{distribution.__name__}{note} is supported")
    if type(extractor) is not FlattenExtractor:
        raise UnsupportedPolicyError(f"FastPolicy: features extractor {type(extractor).__name__}: only "
                                     "FlattenExtractor is supported")


def _linear(module, where: str) -> nn.Linear:
    if type(module) is not nn.Linear:
        raise UnsupportedPolicyError(f"FastPolicy: {where} is a {type(module).__name__}: only nn.Linear is "
                                     "supported")
    return module


def _mlp(seq, where: str) -> list:
    """The (Linear, activation class) pairs of an SB3 ``create_mlp`` Sequential (Linear, activation, ...)."""
    if type(seq) is not nn.Sequential:
        raise UnsupportedPolicyError(f"FastPolicy: {where} is a {type(seq).__name__}: only nn.Sequential is "
                                     "supported")
    modules = list(seq)
    if len(modules) % 2:
        raise UnsupportedPolicyError(f"FastPolicy: {where} ({seq}): expected Linear and activation layers in "
                                     "pairs")
    layers = []
    for i in range(0, len(modules), 2):
        lin, act = _linear(modules[i], f"{where}[{i}]"), type(modules[i + 1])
        if act not in _ACTIVATIONS:
            raise UnsupportedPolicyError(f"FastPolicy: {where}[{i + 1}] is a {act.__name__}: only "
                                         f"{' and '.join(a.__name__ for a in _ACTIVATIONS)} activations are "
                                         "supported")
        layers.append((lin, act))
    return layers
