"""The weights-only agent format: an agent that loads without running any code from its files (issue #27).

An SB3 ``model.zip`` is a zip whose ``data`` entry holds cloudpickled objects (the learning-rate schedule, the spaces,
the policy class); ``PPO.load`` unpickles them, so loading a ``model.zip`` from someone else runs whatever code they
put there. ``vecnormalize.pkl`` is a pickle too. A benchmark that grades other people's agents reads neither. Every
agent folder this project writes holds, beside them:

* ``policy.safetensors``: the policy network's ``state_dict`` in the `safetensors <https://huggingface.co/docs/
  safetensors>`_ format (a JSON header and raw little-endian tensors: no pickle, no code path at all);
* ``policy.json``: what builds the network to load them into, as plain JSON values checked against closed lists:
  the algorithm (``ppo``: SB3's ``ActorCriticPolicy``, or :class:`agents.gd_set.GDSetPolicy` with its ``k_max``,
  ``residual`` and ``token_width``; ``sac``: ``SACPolicy``), ``net_arch``, the activation's name and the few settings
  that shape the layers (``use_sde``, ``log_std_init``, ``n_critics``, ...);
* and, as before, ``normalization.json`` (the observation statistics), ``scenario.json`` and ``settings.json``.

The observation and action spaces are the environment's for that scenario and configuration (an agent is only ever
played there), so nothing of them is stored. :func:`load_policy` builds the SB3 policy and loads the tensors with
``strict=True`` (a missing, extra or misshapen tensor is an :class:`~agents.agent.AgentError` naming it);
:class:`PolicyModel` gives it the part of an SB3 model's interface that playing uses (``policy``, ``predict``, the
spaces), so :class:`~agents.agent.TrainedAgent`, its fast deterministic path and ensembles play it exactly as the
model it came from (``tests/test_weights.py`` checks bit-for-bit equal actions, same process).

``model.zip`` and ``vecnormalize.pkl`` stay in a training run's folders: ``train.py --resume`` reads them to go on
training (the optimiser's state, the reward statistics), and loading an agent from them is an explicit trust
(``TrainedAgent.load(folder, trust_pickle=True)``, ``evaluate.py --trust-pickle``).

    python -m agents.weights FOLDER [FOLDER ...] --trust-pickle

writes the two files into agent folders that have only a ``model.zip`` (folders saved before this format, or by SB3
itself with this project's ``settings.json``, ``scenario.json`` and ``normalization.json``); it unpickles each
``model.zip`` once, so run it only on folders you trust. The shipped agents under ``models/`` were converted so.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

__all__ = ["POLICY_WEIGHTS_FILE", "POLICY_SPEC_FILE", "FORMAT", "PolicyModel", "policy_spec", "save_policy",
           "load_policy", "has_weights", "convert_folder", "save_gaussian_mlp"]

from .agent import POLICY_SPEC_FILE, POLICY_WEIGHTS_FILE, AgentError, has_weights

FORMAT = "uav-secure-env/policy-v1"

#: activation name in policy.json -> torch module class (only these)
_ACTIVATIONS = ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU")
#: per algorithm: the SB3 policy class and the constructor settings policy.json holds, each with its JSON type
_SETTINGS = {
    "ppo": {"use_sde": bool, "log_std_init": float, "full_std": bool, "use_expln": bool, "squash_output": bool,
            "share_features_extractor": bool, "ortho_init": bool},
    "sac": {"use_sde": bool, "log_std_init": float, "use_expln": bool, "clip_mean": float, "n_critics": int,
            "share_features_extractor": bool},
}


#: the GD-set policy's own constructor settings (agents.gd_set.GDSetPolicy), with their JSON types
_SET_SETTINGS = {"k_max": int, "residual": bool, "token_width": int}


def _policy_class(algo: str, name: str | None = None):
    """The SB3 policy class of ``algo`` (``name``: ``GDSetPolicy`` for the GD-set network of a PPO agent)."""
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy

    if algo == "ppo" and name == "GDSetPolicy":
        from .gd_set import GDSetPolicy

        return GDSetPolicy
    return {"ppo": ActorCriticPolicy, "sac": SACPolicy}[algo]


def _is_set(spec_or_policy) -> bool:
    name = spec_or_policy.get("policy_class") if isinstance(spec_or_policy, dict) else type(spec_or_policy).__name__
    return name == "GDSetPolicy"


def policy_spec(policy, algo: str) -> dict[str, Any]:
    """``policy.json`` for an SB3 policy: what rebuilds it; anything the format cannot rebuild raises ValueError."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    if algo not in _SETTINGS:
        raise ValueError(f"weights format: algo must be one of {sorted(_SETTINGS)}, got {algo!r}")
    name = type(policy).__name__ if _is_set(policy) else None
    if type(policy) is not _policy_class(algo, name):
        raise ValueError(f"weights format: a {algo} agent's policy must be exactly {_policy_class(algo).__name__} "
                         f"(MlpPolicy){' or GDSetPolicy' if algo == 'ppo' else ''}, got {type(policy).__name__}")
    params = policy._get_constructor_parameters()
    if params.get("features_extractor_class") is not FlattenExtractor or params.get("features_extractor_kwargs"):
        raise ValueError("weights format: only the FlattenExtractor (MlpPolicy) is stored")
    activation = params["activation_fn"].__name__
    if activation not in _ACTIVATIONS or params["activation_fn"].__module__ != "torch.nn.modules.activation":
        raise ValueError(f"weights format: activation must be one of torch.nn's {_ACTIVATIONS}, got {activation}")
    spec = {"format": FORMAT, "algo": algo, "policy_class": _policy_class(algo, name).__name__,
            "net_arch": _check_net_arch(params["net_arch"]), "activation_fn": activation}
    for key in {**_SETTINGS[algo], **(_SET_SETTINGS if name else {})}:
        if params.get(key) is not None:
            spec[key] = params[key]
    _check_spec(spec, "policy")
    return spec


def _check_net_arch(net_arch):
    def sizes(v) -> bool:
        return isinstance(v, list) and all(isinstance(n, int) and not isinstance(n, bool) and 0 < n <= 4096 for n in v)

    if isinstance(net_arch, dict):
        if set(net_arch) - {"pi", "vf", "qf"} or not all(sizes(v) for v in net_arch.values()):
            raise ValueError(f"net_arch must map pi/vf/qf to lists of layer sizes in [1, 4096], got {net_arch!r}")
        return {k: list(v) for k, v in net_arch.items()}
    if not sizes(list(net_arch) if isinstance(net_arch, tuple) else net_arch):
        raise ValueError(f"net_arch must be a list of layer sizes in [1, 4096], got {net_arch!r}")
    return list(net_arch)


def _check_spec(spec, path) -> dict[str, Any]:
    """``policy.json``'s content, every key and type checked (an unknown key is an error, not ignored)."""
    if not isinstance(spec, dict):
        raise AgentError(f"agent policy file {path}: expected a JSON object, got {type(spec).__name__}")
    if spec.get("format") != FORMAT:
        raise AgentError(f"agent policy file {path}: format must be {FORMAT!r}, got {spec.get('format')!r}")
    algo = spec.get("algo")
    if algo not in _SETTINGS:
        raise AgentError(f"agent policy file {path}: algo must be one of {sorted(_SETTINGS)}, got {algo!r}")
    classes = [_policy_class(algo).__name__] + (["GDSetPolicy"] if algo == "ppo" else [])
    if spec.get("policy_class") not in classes:
        raise AgentError(f"agent policy file {path}: policy_class must be {' or '.join(classes)} for {algo}, "
                         f"got {spec.get('policy_class')!r}")
    if spec.get("activation_fn") not in _ACTIVATIONS:
        raise AgentError(f"agent policy file {path}: activation_fn must be one of {list(_ACTIVATIONS)}, got "
                     f"{spec.get('activation_fn')!r}")
    try:
        _check_net_arch(spec.get("net_arch"))
    except ValueError as exc:
        raise AgentError(f"agent policy file {path}: {exc}") from None
    allowed = {**_SETTINGS[algo], **(_SET_SETTINGS if _is_set(spec) else {})}
    for key, value in spec.items():
        if key in ("format", "algo", "policy_class", "activation_fn", "net_arch"):
            continue
        if key not in allowed:
            raise AgentError(f"agent policy file {path}: unknown key {key!r} (allowed for {algo}: {sorted(allowed)})")
        kind = allowed[key]
        top = 1024 if key == "token_width" else 64 if key == "k_max" else 16
        ok = (isinstance(value, bool) if kind is bool else
              isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= top if kind is int else
              isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value))
        if not ok:
            raise AgentError(f"agent policy file {path}: {key} must be a {kind.__name__}"
                             f"{f' in [1, {top}]' if kind is int else ''}, got {value!r}")
    if _is_set(spec) and not all(key in spec for key in _SET_SETTINGS):
        raise AgentError(f"agent policy file {path}: a GDSetPolicy needs {sorted(_SET_SETTINGS)}")
    return spec


def save_policy(folder: Path, policy, algo: str) -> None:
    """Write ``policy.safetensors`` and ``policy.json`` of an SB3 policy into ``folder`` (an agent save's tmp
    folder: :func:`agents.agent.save_agent` makes the folder whole and atomic)."""
    from safetensors.torch import save

    spec = policy_spec(policy, algo)
    state = {k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}
    (folder / POLICY_WEIGHTS_FILE).write_bytes(save(state, metadata={"format": FORMAT, "algo": algo}))
    (folder / POLICY_SPEC_FILE).write_text(json.dumps(spec, indent=2) + "\n")


class PolicyModel:
    """An SB3 policy with the part of an SB3 model's interface that playing uses: ``policy``, ``predict``,
    ``observation_space``, ``action_space``, ``num_timesteps`` (from the agent's settings) and ``algo``."""

    def __init__(self, policy, num_timesteps: int | None = None):
        self.policy, self.algo = policy, "sac" if type(policy).__name__ == "SACPolicy" else "ppo"
        self.observation_space, self.action_space = policy.observation_space, policy.action_space
        self.num_timesteps = num_timesteps

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        return self.policy.predict(observation, state=state, episode_start=episode_start, deterministic=deterministic)


def load_policy(src: Path, algo: str, scenario, env_config=None, num_timesteps: int | None = None) -> PolicyModel:
    """The SB3 policy of ``src``'s weights-only files, built for the environment of ``scenario`` and ``env_config``;
    a damaged or mismatched file raises :class:`~agents.agent.AgentError` naming it. Nothing here unpickles."""
    import torch
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    from uav_secure_env import DualUAVSecureEnv
    from uav_secure_env.scenario import read_json

    spec = _check_spec(read_json(src / POLICY_SPEC_FILE, "agent policy", AgentError), src / POLICY_SPEC_FILE)
    if spec["algo"] != algo:
        raise AgentError(f"agent policy file {src / POLICY_SPEC_FILE}: a {spec['algo']} policy, but settings.json "
                         f"says algo {algo!r}")
    path = src / POLICY_WEIGHTS_FILE
    try:
        state = load_file(str(path), device="cpu")
    except (SafetensorError, OSError, ValueError) as exc:
        raise AgentError(f"agent weights {path}: cannot read it ({type(exc).__name__}: {exc})") from None
    env = DualUAVSecureEnv(scenario=scenario, config=env_config)
    kwargs = {k: v for k, v in spec.items() if k in _SETTINGS[algo] or (_is_set(spec) and k in _SET_SETTINGS)}
    if _is_set(spec):  # the spaces of k_max GDs (uav_secure_env.padded_env)
        from uav_secure_env.padded_env import PadGDs

        if spec["k_max"] < scenario.n_gds:
            raise AgentError(f"agent policy file {src / POLICY_SPEC_FILE}: k_max {spec['k_max']} is below the K = "
                             f"{scenario.n_gds} of its scenario.json")
        env = PadGDs(env, spec["k_max"])
    activation = getattr(torch.nn, spec["activation_fn"])
    try:
        policy = _policy_class(algo, spec["policy_class"])(env.observation_space, env.action_space, lambda _: 0.0,
                                                           net_arch=spec["net_arch"], activation_fn=activation,
                                                           **kwargs)
    except ValueError as exc:  # GDSetPolicy's own check of the spaces
        raise AgentError(f"agent policy file {src / POLICY_SPEC_FILE}: {exc}") from None
    env.close()
    expected = policy.state_dict()
    missing, extra = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    shapes = [k for k in expected if k in state and tuple(state[k].shape) != tuple(expected[k].shape)]
    if missing or extra or shapes:
        what = "; ".join(p for p in (f"missing {missing}" if missing else "", f"unexpected {extra}" if extra else "",
                                     f"misshapen {shapes}" if shapes else "") if p)
        raise AgentError(f"agent weights {path}: do not fit a {spec['policy_class']} with net_arch "
                         f"{spec['net_arch']} for K = {scenario.n_gds} GDs ({what}): a folder trained for another K, "
                         "another network, or a damaged file")
    if any(not torch.isfinite(t).all() for t in state.values() if t.is_floating_point()):
        raise AgentError(f"agent weights {path}: holds NaN or infinite weights")
    policy.load_state_dict({k: v.to(expected[k].dtype) for k, v in state.items()}, strict=True)
    policy.set_training_mode(False)
    return PolicyModel(policy, num_timesteps)


def save_gaussian_mlp(folder: str | Path, actor, log_std, scenario, *, critic=None, activation: str = "Tanh",
                      env_config=None, normalization: dict[str, Any] | None = None,
                      settings: dict[str, Any] | None = None) -> Path:
    """Save a Gaussian MLP policy trained anywhere (CleanRL, skrl, JAX, ...) as an agent folder that ``evaluate.py``,
    ensembles and :func:`uav_secure_env.benchmark.grade` read, in the weights-only format.

    ``actor``: the mean network's ``torch.nn.Linear`` layers in order (an activation ``activation`` between them, none
    after the last), or ``(weight [out, in], bias [out])`` pairs; ``log_std``: the state-independent log standard
    deviation ``[act_dim]``. It becomes SB3's ``ActorCriticPolicy`` (``MlpPolicy``), whose deterministic action is
    the mean clipped to [-1, 1]; ``critic`` likewise fills its value network (same hidden sizes as given; left as
    initialised if None: grading never uses it). ``normalization``: the observation statistics the actor expects,
    ``{"mean", "var", "epsilon", "clip_obs"}`` applied as ``clip((obs - mean) / sqrt(var + epsilon), +-clip_obs)``.
    ``settings`` (JSON) are stored with ``algo: "ppo"``; the folder is written all or nothing.
    """
    import numpy as np
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    from uav_secure_env import DualUAVSecureEnv, EnvConfig

    from .agent import save_agent

    def pairs(layers):
        out = []
        for layer in layers:
            w, b = (layer.weight, layer.bias) if hasattr(layer, "weight") else layer
            out.append((torch.as_tensor(np.asarray(w.detach() if hasattr(w, "detach") else w), dtype=torch.float32),
                        torch.as_tensor(np.asarray(b.detach() if hasattr(b, "detach") else b), dtype=torch.float32)))
        return out

    if activation not in _ACTIVATIONS:
        raise ValueError(f"activation: must be one of {list(_ACTIVATIONS)}, got {activation!r}")
    actor_w = pairs(actor)
    critic_w = None if critic is None else pairs(critic)
    if len(actor_w) < 1:
        raise ValueError("actor: needs at least one layer (the output layer)")
    config = env_config if env_config is None or isinstance(env_config, EnvConfig) else EnvConfig().replace(
        **env_config)
    env = DualUAVSecureEnv(scenario=scenario, config=config)
    hidden = [int(w.shape[0]) for w, _ in actor_w[:-1]]
    vf = hidden if critic_w is None else [int(w.shape[0]) for w, _ in critic_w[:-1]]
    policy = ActorCriticPolicy(env.observation_space, env.action_space, lambda _: 0.0,
                               net_arch={"pi": hidden, "vf": vf}, activation_fn=getattr(torch.nn, activation))
    env.close()
    state = policy.state_dict()
    names = [f"mlp_extractor.policy_net.{2 * i}" for i in range(len(hidden))] + ["action_net"]
    values = [f"mlp_extractor.value_net.{2 * i}" for i in range(len(vf))] + ["value_net"]
    for prefixes, layers in ((names, actor_w), (values, critic_w or [])):
        for prefix, (w, b) in zip(prefixes, layers):
            if tuple(w.shape) != tuple(state[f"{prefix}.weight"].shape) or tuple(b.shape) != tuple(
                    state[f"{prefix}.bias"].shape):
                raise ValueError(f"{prefix}: a layer of shape {list(w.shape)} does not fit the environment's "
                                 f"observation and action sizes ({list(state[prefix + '.weight'].shape)} expected)")
            state[f"{prefix}.weight"], state[f"{prefix}.bias"] = w, b
    state["log_std"] = torch.as_tensor(np.asarray(log_std.detach() if hasattr(log_std, "detach") else log_std),
                                       dtype=torch.float32).reshape(state["log_std"].shape)
    policy.load_state_dict(state, strict=True)
    settings = {**(settings or {}), "algo": "ppo"}
    if config is not None:
        import dataclasses

        settings["env_config"] = dataclasses.asdict(config)
    if normalization is not None:
        normalization = {k: (np.asarray(v, dtype=float).tolist() if k in ("mean", "var") else float(v))
                         for k, v in normalization.items()}
    return save_agent(folder, PolicyModel(policy), None, scenario, settings, normalization=normalization)


def convert_folder(folder: str | Path) -> Path:
    """Write the weights-only files into an agent folder that has only SB3's ``model.zip`` (unpickles it: trusted
    folders only). Each file is written whole (atomic rename); the agent then loads without ``trust_pickle``."""
    import tempfile

    from .agent import TrainedAgent, agent_source

    src = agent_source(folder)
    agent = TrainedAgent.load(src, trust_pickle=True)
    with tempfile.TemporaryDirectory(dir=src) as tmp:
        save_policy(Path(tmp), agent.model.policy, agent.settings["algo"])
        for name in (POLICY_WEIGHTS_FILE, POLICY_SPEC_FILE):
            (Path(tmp) / name).replace(src / name)
    TrainedAgent.load(src)  # loads back without unpickling
    return src


def main(argv: list[str] | None = None) -> int:
    from uav_secure_env.cli import ArgumentParser, path_arg

    parser = ArgumentParser(prog="python -m agents.weights", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", type=path_arg, nargs="+", help="agent folders with a model.zip (not ensembles: "
                        "convert their members)")
    parser.add_argument("--trust-pickle", action="store_true", required=True,
                        help="required: converting unpickles each model.zip, which runs any code it holds")
    args = parser.parse_args(argv)
    for folder in args.folders:
        print(f"wrote {convert_folder(folder) / POLICY_WEIGHTS_FILE}")
    return 0


if __name__ == "__main__":
    from uav_secure_env.cli import run_cli

    run_cli(lambda: main(sys.argv[1:]))
