"""PPO compiled end to end on the JAX environment (issue #23): rollout, GAE and the clipped epochs in one ``jit``,
seeds under ``vmap``.

A single module in the CleanRL / PureJaxRL style, read top to bottom. It is SB3's PPO as ``train.py`` runs it
(:class:`~agents.config.PPOConfig`'s numbers, the same meaning), on :class:`~uav_secure_env.jax_env.DualUAVSecureJaxEnv`:

* **Networks** (SB3's ``MlpPolicy``): separate policy and value MLPs of ``net_arch`` tanh layers, orthogonal
  initialisation (gain sqrt(2) for the hidden layers, 0.01 for the action mean, 1 for the value), zero biases; a
  Gaussian policy with a state-independent log standard deviation starting at ``log_std_init``. The sampled action
  is kept for the log-probability and clipped to [-1, 1] for the environment, as SB3 does.
* **Normalisation** (SB3's ``VecNormalize(norm_obs=True, norm_reward=True, clip_obs=10)``, which ``train.py`` wraps
  the environments in): running moments of the raw observations, updated with every step's batch (and the first
  observations), observations normalised and clipped to +-10; rewards divided by the running standard deviation of
  the discounted return and clipped to +-10.
* **Update** (SB3's ``PPO.train``): ``rollout_size // n_envs`` steps of each environment, GAE (``gamma``,
  ``gae_lambda``), ``n_epochs`` passes over the rollout in shuffled minibatches of ``batch_size``, advantages
  normalised per minibatch, the clipped surrogate, the unclipped value loss weighted by ``vf_coef``, the entropy
  bonus ``ent_coef``, gradients clipped to ``max_grad_norm``, Adam (eps 1e-5) at ``learning_rate``, or with
  ``anneal_lr`` at ``learning_rate * (1 - steps so far / total steps)`` per update, SB3's linear schedule.

:func:`make_trainer` returns pure functions of a :class:`TrainState`: ``init(key)`` and ``train(state, updates)``
(``updates`` PPO updates, one ``lax.scan``); ``jax.vmap`` over keys trains seeds at once. ``train.py`` calls
``train`` in chunks and grades the policy between them as an SB3 copy (:mod:`agents.jax_run`);
:func:`deterministic_action` is that policy's action in JAX.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

try:
    import flax.linen as nn
    import jax
    import jax.numpy as jnp
    import optax
except ImportError as missing:  # the core install has no JAX
    raise ImportError(f"agents.jax_ppo needs the jax extra ({missing.name} is not installed): "
                      f"pip install -e '.[jax]'") from missing

from uav_secure_env.actions import IDX_SCHEDULE

from .config import PPOConfig

__all__ = ["Actor", "Critic", "Moments", "Rollout", "TrainState", "Trainer", "make_trainer", "gae",
           "clipped_surrogate", "learning_rate_at", "update_moments", "normalize", "deterministic_action"]

CLIP_OBS = 10.0  # VecNormalize's clip_obs (train.py's)
CLIP_REWARD = 10.0  # VecNormalize's clip_reward
EPSILON = 1e-8  # VecNormalize's epsilon
ADAM_EPS = 1e-5  # SB3's Adam epsilon


# ----------------------------------------------------------------------------------------------------- networks
def orthogonal(scale: float):
    """Flax's ``nn.initializers.orthogonal(scale)`` (its Gaussian draw, QR and sign fix; equal to float32 rounding)
    with the QR done by numpy on the host: jaxlib's CPU QR kernel, run for several layers at once on XLA's two-thread
    pool of a 2-core machine, can wait on itself for ever (seen with 8 seeds under ``vmap``: every pool thread
    blocked inside ``lapack_sgeqrf``)."""

    def init(key, shape, dtype=jnp.float32):
        n_cols = shape[-1]
        n_rows = int(np.prod(shape)) // n_cols
        tall = (n_rows, n_cols) if n_rows >= n_cols else (n_cols, n_rows)
        a = jax.random.normal(key, tall, dtype)

        def qr_signed(m):
            q, r = np.linalg.qr(np.asarray(m))
            return (q * np.sign(np.diag(r))).astype(m.dtype)

        q = jax.pure_callback(qr_signed, jax.ShapeDtypeStruct(tall, dtype), a, vmap_method="sequential")
        return scale * (q if n_rows >= n_cols else q.T).reshape(shape)

    return init


def _hidden(x, widths):
    """SB3's hidden tanh layers (orthogonal weights of gain sqrt(2), zero biases); called inside a compact method."""
    for width in widths:
        x = nn.tanh(nn.Dense(width, kernel_init=orthogonal(np.sqrt(2.0)),
                             bias_init=nn.initializers.zeros)(x))
    return x


class Actor(nn.Module):
    """The Gaussian policy's mean (tanh MLP) and its state-independent log standard deviation."""

    action_dim: int
    hidden: tuple[int, ...]
    log_std_init: float

    @nn.compact
    def __call__(self, obs):
        x = _hidden(obs, self.hidden)
        mean = nn.Dense(self.action_dim, kernel_init=orthogonal(0.01),
                        bias_init=nn.initializers.zeros)(x)
        log_std = self.param("log_std", nn.initializers.constant(self.log_std_init), (self.action_dim,))
        return mean, log_std


class Critic(nn.Module):
    """The state value (tanh MLP)."""

    hidden: tuple[int, ...]

    @nn.compact
    def __call__(self, obs):
        x = _hidden(obs, self.hidden)  # (first: the layers are named Dense_0, Dense_1, ... in the order made)
        return nn.Dense(1, kernel_init=orthogonal(1.0), bias_init=nn.initializers.zeros)(x)[..., 0]


class SetEncoder(nn.Module):
    """:class:`agents.gd_set.GDSetEncoder` in flax (the same layers, names and initialisation): ``obs -> (h, e)``."""

    tokens: tuple  # [K][3] observation indices of each GD's token
    mask: tuple  # [K] of gd_present
    globals_: tuple  # [G] of the rest
    hidden: tuple[int, ...]
    token_width: int

    @nn.compact
    def __call__(self, obs):
        gain = orthogonal(np.sqrt(2.0))
        e = obs[..., np.asarray(self.tokens)]
        for i in range(2):
            e = nn.tanh(nn.Dense(self.token_width, kernel_init=gain, bias_init=nn.initializers.zeros,
                                 name=f"token_{i}")(e))
        present = (obs[..., np.asarray(self.mask)] > 0.5).astype(obs.dtype)
        pooled = jnp.sum(e * present[..., None], axis=-2) / jnp.maximum(jnp.sum(present, axis=-1, keepdims=True), 1.0)
        h = jnp.concatenate((obs[..., np.asarray(self.globals_)], pooled), axis=-1)
        for i, width in enumerate(self.hidden):
            h = nn.tanh(nn.Dense(width, kernel_init=gain, bias_init=nn.initializers.zeros, name=f"trunk_{i}")(h))
        return h, e


def set_fields(layout) -> dict:
    """:class:`SetEncoder`'s index fields (hashable tuples) from an :class:`agents.gd_set.SetLayout`."""
    return {"tokens": tuple(map(tuple, layout.tokens.tolist())), "mask": tuple(layout.mask.tolist()),
            "globals_": tuple(layout.globals.tolist())}


class SetActor(nn.Module):
    """:class:`agents.gd_set.GDSetPolicy`'s actor in flax: velocities, powers and "no GD" from ``h``, each GD's
    score ``q(h) . e_k + c . e_k``; the state-independent log standard deviation."""

    tokens: tuple
    mask: tuple
    globals_: tuple
    hidden: tuple[int, ...]
    token_width: int
    log_std_init: float

    @nn.compact
    def __call__(self, obs):
        h, e = SetEncoder(self.tokens, self.mask, self.globals_, self.hidden, self.token_width, name="encoder")(obs)
        small = dict(kernel_init=orthogonal(0.01), bias_init=nn.initializers.zeros)
        fixed = nn.Dense(IDX_SCHEDULE + 1, name="fixed", **small)(h)
        query = nn.Dense(self.token_width, name="query", **small)(h)
        scores = jnp.einsum("...e,...ke->...k", query, e) + nn.Dense(1, name="key", **small)(e)[..., 0]
        mean = jnp.concatenate((fixed[..., :IDX_SCHEDULE], scores, fixed[..., IDX_SCHEDULE:]), axis=-1)
        log_std = self.param("log_std", nn.initializers.constant(self.log_std_init), (mean.shape[-1],))
        return mean, log_std


class SetCritic(nn.Module):
    """:class:`agents.gd_set.GDSetPolicy`'s critic in flax: the value from its own encoder's ``h``."""

    tokens: tuple
    mask: tuple
    globals_: tuple
    hidden: tuple[int, ...]
    token_width: int

    @nn.compact
    def __call__(self, obs):
        h, _ = SetEncoder(self.tokens, self.mask, self.globals_, self.hidden, self.token_width, name="encoder")(obs)
        return nn.Dense(1, kernel_init=orthogonal(1.0), bias_init=nn.initializers.zeros, name="value")(h)[..., 0]


def _log_prob(mean, log_std, action, weights=None):
    """The diagonal Gaussian's log-density of ``action`` (summed over its entries; ``weights`` 0 leaves an entry out:
    a padded GD's score, which acts on nothing)."""
    z = (action - mean) / jnp.exp(log_std)
    terms = -0.5 * z * z - log_std - 0.5 * np.log(2.0 * np.pi)
    return jnp.sum(terms if weights is None else terms * weights, axis=-1)


def _entropy(log_std, weights=None):
    terms = log_std + 0.5 * np.log(2.0 * np.pi * np.e)
    return jnp.sum(terms if weights is None else terms * weights, axis=-1)


# ------------------------------------------------------------------------------------------------ normalisation
class Moments(NamedTuple):
    """Running mean and variance over ``count`` samples (SB3's ``RunningMeanStd``: count starts at 1e-4)."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array

    @classmethod
    def empty(cls, shape) -> "Moments":
        return cls(jnp.zeros(shape), jnp.ones(shape), jnp.asarray(1e-4))


def update_moments(m: Moments, batch) -> Moments:
    """``m`` merged with a batch of samples (leading axis), Chan et al.'s parallel formula as SB3's."""
    b_mean, b_var, b_count = jnp.mean(batch, axis=0), jnp.var(batch, axis=0), batch.shape[0]
    delta = b_mean - m.mean
    total = m.count + b_count
    mean = m.mean + delta * b_count / total
    m2 = m.var * m.count + b_var * b_count + delta * delta * m.count * b_count / total
    return Moments(mean, m2 / total, total)


def normalize(m: Moments, obs):
    """VecNormalize's observation: ``clip((obs - mean) / sqrt(var + eps), -10, 10)``."""
    return jnp.clip((obs - m.mean) / jnp.sqrt(m.var + EPSILON), -CLIP_OBS, CLIP_OBS)


# ---------------------------------------------------------------------------------------------------- PPO pieces
def gae(rewards, values, dones, last_value, gamma: float, lam: float):
    """Generalised advantage estimates and returns of a ``[T, B]`` rollout (SB3's ``compute_returns_and_advantage``):
    ``dones[t]`` ends the episode at step t (no bootstrap past it), ``last_value`` the value after the last step."""

    def back(carry, x):
        advantage, next_value = carry
        reward, value, done = x
        live = 1.0 - done
        delta = reward + gamma * next_value * live - value
        advantage = delta + gamma * lam * live * advantage
        return (advantage, value), advantage

    _, advantages = jax.lax.scan(back, (jnp.zeros_like(last_value), last_value), (rewards, values, dones),
                                 reverse=True)
    return advantages, advantages + values


def clipped_surrogate(log_ratio, advantages, clip_range: float):
    """PPO's clipped policy loss ``-mean(min(r A, clip(r, 1 - c, 1 + c) A))`` with ``r = exp(log_ratio)``."""
    ratio = jnp.exp(log_ratio)
    return -jnp.mean(jnp.minimum(ratio * advantages, jnp.clip(ratio, 1.0 - clip_range, 1.0 + clip_range) * advantages))


def learning_rate_at(config: PPOConfig, update, rollout_steps: int, total_timesteps: int):
    """The step size of PPO update ``update`` (0-based): constant, or with ``anneal_lr`` SB3's linear schedule at the
    progress after that update's rollout, ``lr * (1 - (update + 1) * rollout_steps / total_timesteps)`` (>= 0)."""
    if not config.anneal_lr:
        return jnp.asarray(config.learning_rate)
    return config.learning_rate * jnp.maximum(1.0 - (update + 1) * rollout_steps / total_timesteps, 0.0)


# ---------------------------------------------------------------------------------------------------- the state
class Rollout(NamedTuple):
    """One PPO rollout, leading axes ``[T, B]``: normalised observations, sampled actions, their log-probabilities,
    values, normalised rewards, episode ends; and the raw rewards (for the learning curve)."""

    obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array
    raw_reward: jax.Array


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class TrainState:
    """Everything a run needs to go on: networks, Adam, normalisation, the environments and the key."""

    actor: Any
    critic: Any
    opt: Any
    obs_moments: Moments
    return_moments: Moments
    returns: jax.Array  # [B] the discounted returns VecNormalize tracks for the reward scale
    env_state: Any
    obs: jax.Array  # [B, D] raw observations of the environments' current steps
    key: jax.Array
    update: jax.Array  # PPO updates done


@dataclass(frozen=True)
class Trainer:
    """The pure functions of one configuration: ``init(key) -> TrainState``, ``train(state, updates) -> (state,
    metrics)`` (``updates`` static; both ``jax.jit``-ed and ``jax.vmap``-able over seeds) and the networks."""

    init: Any
    train: Any
    actor: Actor
    critic: Critic
    n_envs: int
    n_steps: int

    @property
    def rollout_steps(self) -> int:
        return self.n_envs * self.n_steps


def make_trainer(config: PPOConfig, env, env_params, n_envs: int, total_timesteps: int) -> Trainer:
    """PPO for ``env`` (a gymnax environment) with ``env_params`` (a bank of scenarios a reset draws from) on
    ``n_envs`` environments; ``total_timesteps`` sets the annealed step size's horizon."""
    n_steps = max(config.rollout_size // n_envs, 1)
    rollout_steps = n_steps * n_envs
    batch_size = min(config.batch_size, rollout_steps)
    n_minibatches = max(rollout_steps // batch_size, 1)
    action_dim = env.num_actions
    obs_dim = env.observation_space(env_params).shape[0]
    if config.gd_set:
        from .gd_set import MASK_MOMENTS, SetLayout

        layout = SetLayout.of(env.k_max, env.config.residual_to != "none")
        if layout.size != obs_dim:
            raise ValueError(f"ppo.gd_set: needs the environment's observe_scenario (observations of {layout.size} "
                             f"entries for k_max = {env.k_max}), got {obs_dim}")
        fields = set_fields(layout)
        actor = SetActor(**fields, hidden=tuple(config.net_arch), token_width=config.token_width,
                         log_std_init=config.log_std_init)
        critic = SetCritic(**fields, hidden=tuple(config.net_arch), token_width=config.token_width)
        mask = np.asarray(layout.mask)

        def weights_of(obs_n):  # the padded GDs' scores act on nothing: out of the log-probability and entropy
            present = (obs_n[..., mask] > 0.5).astype(obs_n.dtype)
            ones = jnp.ones((*obs_n.shape[:-1], 1), obs_n.dtype)
            return jnp.concatenate([jnp.broadcast_to(ones, (*obs_n.shape[:-1], IDX_SCHEDULE)), present, ones], axis=-1)

        def moments_of(m: Moments) -> Moments:  # the mask passes the normalisation as 0 and 1
            return m._replace(mean=m.mean.at[mask].set(MASK_MOMENTS[0]), var=m.var.at[mask].set(MASK_MOMENTS[1]))
    else:
        actor = Actor(action_dim, tuple(config.net_arch), config.log_std_init)
        critic = Critic(tuple(config.net_arch))

        def weights_of(obs_n):  # every action entry acts
            return None

        def moments_of(m: Moments) -> Moments:  # every observation entry is normalised
            return m
    schedule = lambda count: learning_rate_at(  # noqa: E731  (count: gradient steps so far)
        config, count // (config.n_epochs * n_minibatches), rollout_steps, total_timesteps)
    tx = optax.chain(optax.clip_by_global_norm(config.max_grad_norm),
                     optax.adam(learning_rate=schedule, eps=ADAM_EPS))
    gamma = config.gamma
    env_step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def init(key) -> TrainState:
        key, k_actor, k_critic, k_env = jax.random.split(key, 4)
        dummy = jnp.zeros((1, obs_dim))
        nets = {"actor": actor.init(k_actor, dummy), "critic": critic.init(k_critic, dummy)}
        obs, env_state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_env, n_envs), env_params)
        return TrainState(actor=nets["actor"], critic=nets["critic"], opt=tx.init(nets),
                          obs_moments=moments_of(update_moments(Moments.empty(obs_dim), obs)),
                          return_moments=Moments.empty(()), returns=jnp.zeros(n_envs), env_state=env_state,
                          obs=obs, key=key, update=jnp.zeros((), jnp.int32))

    def rollout(state: TrainState):
        def one(carry, _):
            s, key = carry
            key, k_act, k_env = jax.random.split(key, 3)
            obs_n = normalize(s.obs_moments, s.obs)
            mean, log_std = actor.apply(s.actor, obs_n)
            action = mean + jnp.exp(log_std) * jax.random.normal(k_act, mean.shape)
            value = critic.apply(s.critic, obs_n)
            next_obs, env_state, reward, terminated, truncated, _ = env_step(
                jax.random.split(k_env, n_envs), s.env_state, jnp.clip(action, -1.0, 1.0), env_params)
            done = jnp.logical_or(terminated, truncated)
            returns = s.returns * gamma + reward
            return_moments = update_moments(s.return_moments, returns)
            scaled = jnp.clip(reward / jnp.sqrt(return_moments.var + EPSILON), -CLIP_REWARD, CLIP_REWARD)
            s = replace(s, obs_moments=moments_of(update_moments(s.obs_moments, next_obs)),
                        return_moments=return_moments, returns=jnp.where(done, 0.0, returns), env_state=env_state,
                        obs=next_obs)
            step = Rollout(obs=obs_n, action=action, log_prob=_log_prob(mean, log_std, action, weights_of(obs_n)),
                           value=value, reward=scaled, done=done.astype(jnp.float32), raw_reward=reward)
            return (s, key), step

        (state, key), traj = jax.lax.scan(one, (state, state.key), None, length=n_steps)
        return replace(state, key=key), traj

    def loss(nets, batch, advantages, returns):
        mean, log_std = actor.apply(nets["actor"], batch.obs)
        weights = weights_of(batch.obs)
        log_prob = _log_prob(mean, log_std, batch.action, weights)
        advantages = (advantages - advantages.mean()) / (advantages.std(ddof=1) + 1e-8)  # torch.std, as SB3
        policy_loss = clipped_surrogate(log_prob - batch.log_prob, advantages, config.clip_range)
        value_loss = jnp.mean((returns - critic.apply(nets["critic"], batch.obs)) ** 2)
        entropy = jnp.mean(_entropy(log_std, weights))
        total = policy_loss + config.vf_coef * value_loss - config.ent_coef * entropy
        approx_kl = jnp.mean((jnp.exp(log_prob - batch.log_prob) - 1.0) - (log_prob - batch.log_prob))
        return total, {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy,
                       "approx_kl": approx_kl}

    def update(state: TrainState, _):
        state, traj = rollout(state)
        last_value = critic.apply(state.critic, normalize(state.obs_moments, state.obs))
        advantages, returns = gae(traj.reward, traj.value, traj.done, last_value, gamma, config.gae_lambda)
        flat = jax.tree.map(lambda x: x.reshape(rollout_steps, *x.shape[2:]), (traj, advantages, returns))

        def epoch(carry, _):
            nets, opt, key = carry
            key, k_perm = jax.random.split(key)
            order = jax.random.permutation(k_perm, rollout_steps)[:n_minibatches * batch_size]
            shuffled = jax.tree.map(lambda x: x[order].reshape(n_minibatches, batch_size, *x.shape[1:]), flat)

            def minibatch(carry, mb):
                nets, opt = carry
                (_, info), grads = jax.value_and_grad(loss, has_aux=True)(nets, *mb)
                updates, opt = tx.update(grads, opt, nets)
                return (optax.apply_updates(nets, updates), opt), info

            (nets, opt), info = jax.lax.scan(minibatch, (nets, opt), shuffled)
            return (nets, opt, key), info

        nets = {"actor": state.actor, "critic": state.critic}
        (nets, opt, key), info = jax.lax.scan(epoch, (nets, state.opt, state.key), None, length=config.n_epochs)
        metrics = {**jax.tree.map(lambda x: x[-1].mean(), info),
                   "episode_return": jnp.sum(traj.raw_reward) / jnp.maximum(jnp.sum(traj.done), 1.0),
                   "learning_rate": learning_rate_at(config, state.update, rollout_steps, total_timesteps)}
        state = replace(state, actor=nets["actor"], critic=nets["critic"], opt=opt, key=key, update=state.update + 1)
        return state, metrics

    def train(state: TrainState, updates: int):
        return jax.lax.scan(update, state, None, length=updates)

    return Trainer(init=jax.jit(init), train=jax.jit(train, static_argnums=1), actor=actor, critic=critic,
                   n_envs=n_envs, n_steps=n_steps)


def deterministic_action(trainer: Trainer, state: TrainState, obs):
    """The policy's mean action for raw observations ``obs`` (``[..., D]``), normalised with the run's moments and
    clipped to [-1, 1], as SB3's ``predict(deterministic=True)``."""
    mean, _ = trainer.actor.apply(state.actor, normalize(state.obs_moments, obs))
    return jnp.clip(mean, -1.0, 1.0)
