"""A policy for any number of GDs (issue #24): the GDs as a set of tokens through a permutation-invariant encoder.

The observation of an environment padded to ``k_max`` GDs (:class:`~uav_secure_env.jax_env.DualUAVSecureJaxEnv` with
``k_max``, or :func:`uav_secure_env.transition.pad_observation` of a smaller K's) under
``EnvConfig.observe_scenario`` splits into (:class:`SetLayout`):

* one **token** per GD: U's offset to it (``u_to_gd``, 2 entries) and its progress toward R_min (``rmin_progress``);
* the **mask**: ``gd_present`` (1 for a GD, 0 for padding), which the trainer keeps out of the observation
  normalisation (its moments stay at mean 0, variance 1 - 1e-8, so it reaches the network as 0 or 1);
* the **globals**: everything else (time left, U, J, E, J to P, the energies and powers left, the heuristic's
  entries of ``residual_to``, the scenario's numbers).

The network (the same in torch, here, and in flax, :mod:`agents.jax_ppo`'s ``SetActor`` / ``SetCritic``):

1. each token through the token encoder phi (two tanh layers of ``token_width``): ``e_k``;
2. the mean of the present GDs' ``e_k`` (masked; a deep set, invariant to the GDs' order), with the globals, through
   the trunk (``net_arch`` tanh layers): ``h``;
3. the actor's head: U's and J's velocities, the two powers and the "no GD" score from ``h`` (a linear layer), and
   each GD's scheduling score ``q(h) . e_k + c . e_k`` (a query from ``h`` against each token, as attention scores
   it), so the scores move with their GDs under any permutation (equivariant); the critic's value from its own ``h``.

The same weights play every K up to ``k_max``: a padded GD's score is never scheduled by the environment, and its
token is left out of the mean. Initialised as SB3's ``MlpPolicy``: orthogonal weights (gain sqrt(2) in the hidden
layers, 0.01 for the action outputs, 1 for the value), zero biases, a state-independent log standard deviation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

from uav_secure_env.actions import IDX_SCHEDULE, action_size
from uav_secure_env.env import observation_layout

__all__ = ["SetLayout", "GDSetEncoder", "GDSetActionHead", "GDSetExtractor", "GDSetPolicy", "StackedSetActors",
           "MASK_KEY", "DEFAULT_TOKEN_WIDTH"]

#: the block that says which GDs are present
MASK_KEY = "gd_present"
#: the token encoder's width
DEFAULT_TOKEN_WIDTH = 32
#: the mask entries' moments, which leave 0 and 1 as they are through the observation normalisation
MASK_MOMENTS = (0.0, 1.0 - 1e-8)


@dataclass(frozen=True)
class SetLayout:
    """Where the tokens, the mask and the globals are in an observation of ``k_max`` GDs (index arrays)."""

    k_max: int
    residual: bool
    tokens: np.ndarray  # [k_max, 3]: per GD, its u_to_gd x, y and rmin_progress entries
    mask: np.ndarray  # [k_max]
    globals: np.ndarray  # [G]
    size: int

    @classmethod
    def of(cls, k_max: int, residual: bool = True) -> "SetLayout":
        layout = observation_layout(k_max, residual, scenario=True)
        u_to_gd, progress = layout["u_to_gd"], layout["rmin_progress"]
        tokens = np.array([[u_to_gd.start + 2 * k, u_to_gd.start + 2 * k + 1, progress.start + k]
                           for k in range(k_max)])
        mask = np.arange(layout[MASK_KEY].start, layout[MASK_KEY].stop)
        per_gd = set(tokens.ravel()) | set(mask)
        size = max(s.stop for s in layout.values())
        return cls(k_max=k_max, residual=residual, tokens=tokens, mask=mask,
                   globals=np.array([i for i in range(size) if i not in per_gd]), size=size)

    @property
    def action_dim(self) -> int:
        return IDX_SCHEDULE + self.k_max + 1


def _orthogonal(layer: nn.Linear, gain: float) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, gain=gain)
    nn.init.zeros_(layer.bias)
    return layer


class GDSetEncoder(nn.Module):
    """Steps 1-2 of the module docstring: ``(obs [B, D]) -> (h [B, H], e [B, K, E], mask [B, K])``."""

    def __init__(self, layout: SetLayout, net_arch: tuple[int, ...], token_width: int = DEFAULT_TOKEN_WIDTH):
        super().__init__()
        self.layout = layout
        for name in ("tokens", "mask", "globals"):
            self.register_buffer(f"_{name}", torch.as_tensor(getattr(layout, name), dtype=torch.long),
                                 persistent=False)
        gain = float(np.sqrt(2.0))
        self.token = nn.ModuleList([_orthogonal(nn.Linear(3, token_width), gain),
                                    _orthogonal(nn.Linear(token_width, token_width), gain)])
        widths = [len(layout.globals) + token_width, *net_arch]
        self.trunk = nn.ModuleList([_orthogonal(nn.Linear(a, b), gain) for a, b in zip(widths[:-1], widths[1:])])
        self.width = widths[-1]

    def forward(self, obs: torch.Tensor):
        e = obs[:, self._tokens]  # [B, K, 3]
        for layer in self.token:
            e = torch.tanh(layer(e))
        mask = (obs[:, self._mask] > 0.5).to(obs.dtype)
        pooled = (e * mask[..., None]).sum(dim=1) / mask.sum(dim=1, keepdim=True).clamp(min=1.0)
        h = torch.cat((obs[:, self._globals], pooled), dim=-1)
        for layer in self.trunk:
            h = torch.tanh(layer(h))
        return h, e, mask


class GDSetActionHead(nn.Module):
    """Step 3, the actor's: ``(h, e) -> mean [B, 9 + K]`` (velocities and powers, the GDs' scores, "no GD")."""

    def __init__(self, width: int, token_width: int):
        super().__init__()
        self.fixed = _orthogonal(nn.Linear(width, IDX_SCHEDULE + 1), 0.01)
        self.query = _orthogonal(nn.Linear(width, token_width), 0.01)
        self.key = _orthogonal(nn.Linear(token_width, 1), 0.01)

    def forward(self, h: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
        fixed = self.fixed(h)
        scores = torch.einsum("be,bke->bk", self.query(h), e) + self.key(e)[..., 0]
        return torch.cat((fixed[:, :IDX_SCHEDULE], scores, fixed[:, IDX_SCHEDULE:]), dim=-1)


class GDSetExtractor(nn.Module):
    """SB3's ``mlp_extractor`` for :class:`GDSetPolicy`: the actor's latent is ``h`` and the tokens flattened (the
    head needs both), the critic's its own ``h``."""

    def __init__(self, layout: SetLayout, net_arch: tuple[int, ...], token_width: int):
        super().__init__()
        self.actor = GDSetEncoder(layout, net_arch, token_width)
        self.critic = GDSetEncoder(layout, net_arch, token_width)
        self.token_width = token_width
        self.latent_dim_pi = self.actor.width + layout.k_max * token_width
        self.latent_dim_vf = self.critic.width

    def forward(self, features: torch.Tensor):
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        h, e, _ = self.actor(features)
        return torch.cat((h, e.flatten(1)), dim=-1)

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.critic(features)[0]


class _LatentHead(nn.Module):
    """SB3's ``action_net`` slot: :class:`GDSetActionHead` on the actor's latent (``h`` then the tokens)."""

    def __init__(self, width: int, k_max: int, token_width: int):
        super().__init__()
        self.width, self.k_max, self.token_width = width, k_max, token_width
        self.head = GDSetActionHead(width, token_width)

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        h, e = latent[:, :self.width], latent[:, self.width:]
        return self.head(h, e.reshape(-1, self.k_max, self.token_width))


class GDSetPolicy(ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` with the set network (module docstring) in place of its MLPs, for playing (and
    grading) policies the compiled trainer trained; ``k_max`` and ``token_width`` are its own settings, ``net_arch``
    the trunk's widths (the same for actor and critic)."""

    def __init__(self, observation_space, action_space, lr_schedule, net_arch=(64, 64), *args, k_max: int,
                 residual: bool = True, token_width: int = DEFAULT_TOKEN_WIDTH, **kwargs):
        self.k_max, self.residual, self.token_width = int(k_max), bool(residual), int(token_width)
        self.set_layout = SetLayout.of(self.k_max, self.residual)
        if observation_space.shape != (self.set_layout.size,) or action_space.shape != (self.set_layout.action_dim,):
            raise ValueError(f"GDSetPolicy: built for observations ({self.set_layout.size},) and actions "
                             f"({self.set_layout.action_dim},) of k_max = {self.k_max} GDs, got "
                             f"{observation_space.shape} and {action_space.shape}")
        self.trunk_arch = tuple(int(n) for n in (net_arch["pi"] if isinstance(net_arch, dict) else net_arch))
        kwargs["ortho_init"] = False  # the modules initialise themselves (SB3's gains, module docstring)
        super().__init__(observation_space, action_space, lr_schedule, list(self.trunk_arch), *args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = GDSetExtractor(self.set_layout, self.trunk_arch, self.token_width)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        self.action_net = _LatentHead(self.mlp_extractor.actor.width, self.k_max, self.token_width)
        self.value_net = _orthogonal(nn.Linear(self.mlp_extractor.latent_dim_vf, 1), 1.0)
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def mean_action(self, observation) -> np.ndarray:
        """The deterministic action of normalised observations ``[D]`` or ``[B, D]`` (the Gaussian's mean clipped to
        [-1, 1], as SB3's ``predict(deterministic=True)``) without SB3's ``predict`` machinery: the actor's layers in
        float32 numpy on views of the parameters (which an optimiser's in-place updates keep current), equal to the
        torch modules' to float32 rounding, about 30 µs a call against torch's 300-600."""
        tokens, trunk, ((wf, bf), (wq, bq), (wk, bk)) = self._numpy_layers()
        lay = self.set_layout
        obs = np.asarray(observation, dtype=np.float32)
        x = obs.reshape(-1, obs.shape[-1])
        e = x[:, lay.tokens]  # [B, K, 3]
        for w, b in tokens:
            e = np.tanh(e @ w + b)
        present = (x[:, lay.mask] > 0.5).astype(np.float32)
        pooled = (e * present[..., None]).sum(axis=1) / np.maximum(present.sum(axis=1, keepdims=True), 1.0)
        h = np.concatenate((x[:, lay.globals], pooled), axis=-1)
        for w, b in trunk:
            h = np.tanh(h @ w + b)
        fixed, query = h @ wf + bf, h @ wq + bq
        scores = (e @ query[..., None])[..., 0] + (e @ wk + bk)[..., 0]
        mean = np.concatenate((fixed[:, :IDX_SCHEDULE], scores, fixed[:, IDX_SCHEDULE:]), axis=-1)
        return np.minimum(np.maximum(mean, -1.0), 1.0).reshape(*obs.shape[:-1], -1)  # (np.clip's wrapper costs more)

    def _numpy_layers(self):
        """The actor's ``(weight [in, out], bias)`` pairs as numpy views of the parameters, made again only where a
        parameter's storage moved (an in-place update, as an optimiser's or ``load_state_dict``'s, keeps them)."""
        bound = self.__dict__.get("_bound")
        if bound is not None and [p.data_ptr() for p in bound[0]] == bound[1]:
            return bound[2]
        enc, head = self.mlp_extractor.actor, self.action_net.head
        layers = (*enc.token, *enc.trunk, head.fixed, head.query, head.key)
        params = [p for layer in layers for p in (layer.weight, layer.bias)]
        views = [(layer.weight.detach().numpy().T, layer.bias.detach().numpy()) for layer in layers]
        n_tok, n_trunk = len(enc.token), len(enc.trunk)
        grouped = (views[:n_tok], views[n_tok:n_tok + n_trunk], views[n_tok + n_trunk:])
        self.__dict__["_bound"] = (params, [p.data_ptr() for p in params], grouped)
        return grouped

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "net_arch": list(self.trunk_arch), "k_max": self.k_max,
                "residual": self.residual, "token_width": self.token_width}


class StackedSetActors:
    """The deterministic actions of M GD-set policies of one architecture in one pass, each on its own observation
    (an ensemble's members, :class:`agents.ensemble.EnsembleAgent`): the actors' layers stacked on a leading member
    axis, one float32 numpy product per layer for all M, equal to each policy's :meth:`GDSetPolicy.mean_action` to
    float32 rounding.

    The weights are copied when it is made (a snapshot, unlike ``mean_action``'s views). The key's weight is folded
    into the query's bias (``q(h) . e + c . e = (q(h) + c) . e``), and every constant has the full shape of what it
    meets (numpy's broadcasting costs more than the arithmetic at these sizes); torch's batched products cost about
    three times as much at this size.
    """

    def __init__(self, policies: list[GDSetPolicy]):
        first = policies[0]
        for i, p in enumerate(policies[1:], 1):
            if (p.k_max, p.residual, _shapes(p)) != (first.k_max, first.residual, _shapes(first)):
                raise ValueError(f"GD-set policy {i}: another architecture than policy 0 (k_max {p.k_max} against "
                                 f"{first.k_max}, residual {p.residual} against {first.residual}, layers "
                                 f"{_shapes(p)} against {_shapes(first)})")
        lay, m = first.set_layout, len(policies)
        self.layout, self._n_globals = lay, len(lay.globals)
        #: the padded observation's entries that a call takes, in its order: the globals, each GD's token, the mask
        self.inputs = np.concatenate((lay.globals, lay.tokens.ravel(), lay.mask))
        tokens, trunk, head = zip(*(p._numpy_layers() for p in policies))  # per policy, as mean_action reads them
        self._tokens = [_stack_layer(layer, lay.k_max) for layer in zip(*tokens)]
        self._trunk = [_stack_layer(layer) for layer in zip(*trunk)]
        (wf, bf), (wq, bq), (wk, bk) = (_stack_layer(layer) for layer in zip(*head))
        self._head = (np.concatenate((wf, wq), axis=-1), np.concatenate((bf, bq + wk.swapaxes(1, 2)), axis=-1))
        self._key_bias = np.ascontiguousarray(np.broadcast_to(bk, (m, lay.k_max, 1)))
        self._count_floor = np.ones((m, 1, 1), dtype=np.float32)  # no GD present: the pool of none is zeros
        self._bounds = (np.full((m, lay.action_dim), -1.0, dtype=np.float32),
                        np.full((m, lay.action_dim), 1.0, dtype=np.float32))

    def __call__(self, x: np.ndarray, n_gds: int) -> np.ndarray:
        """Each policy's deterministic action of its own normalised observation: ``x`` ``[M, len(inputs)]`` (float32,
        the entries :attr:`inputs` names) -> ``[M, 9 + n_gds]`` (the mean clipped to [-1, 1], as ``mean_action``
        clips it), with the scores of the first ``n_gds`` GDs only: an observation of K GDs padded to ``k_max``
        (:func:`uav_secure_env.transition.pad_index`) has its GDs first, and ``unpad_action`` drops the others'."""
        m, g, k = len(x), self._n_globals, self.layout.k_max
        e = x[:, g:g + 3 * k].reshape(m, k, 3)  # [M, K, 3]
        for w, b in self._tokens:
            e = _tanh_layer(e, w, b)
        present = (x[:, None, g + 3 * k:] > 0.5).astype(np.float32)  # [M, 1, K]
        pooled = present @ e
        pooled /= np.maximum(present.sum(axis=-1, keepdims=True), self._count_floor)
        h = np.concatenate((x[:, None, :g], pooled), axis=-1)  # [M, 1, G + E]
        for w, b in self._trunk:
            h = _tanh_layer(h, w, b)
        out = h @ self._head[0]  # [M, 1, 9 + E]: the fixed outputs (the last one "no GD"), then the query
        out += self._head[1]
        scores = e[:, :n_gds] @ out[..., IDX_SCHEDULE + 1:].swapaxes(1, 2)  # [M, n_gds, 1]
        scores += self._key_bias[:, :n_gds]
        mean = np.concatenate((out[:, 0, :IDX_SCHEDULE], scores[..., 0], out[:, 0, IDX_SCHEDULE:IDX_SCHEDULE + 1]),
                              axis=-1)
        low, high = (bound[:, :action_size(n_gds)] for bound in self._bounds)
        np.maximum(mean, low, out=mean)  # np.clip's wrapper costs more
        return np.minimum(mean, high, out=mean)


def _shapes(policy: GDSetPolicy) -> list[tuple[int, ...]]:
    """The shapes of a policy's actor layers (``_numpy_layers``' weights)."""
    return [w.shape for group in policy._numpy_layers() for w, _ in group]


def _stack_layer(layer, rows: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """One layer of M policies (their ``(weight [in, out], bias [out])``) as ``(W [M, in, out], b [M, rows, out])``:
    the biases repeated over the ``rows`` of the products they are added to."""
    weights, biases = zip(*layer)
    bias = np.stack(biases)[:, None, :]
    return np.stack(weights), np.ascontiguousarray(np.broadcast_to(bias, (len(biases), rows, bias.shape[-1])))


def _tanh_layer(x: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``tanh(x @ w + b)``, in place after the product."""
    y = x @ w
    y += b
    return np.tanh(y, out=y)
