"""A saved agent: one folder with the model, its normalisation, the scenario and the training settings."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pickle
import shutil
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.vec_env import VecNormalize

from uav_secure_env import EnvConfig, Scenario, ScenarioError, observation_layout
from uav_secure_env.actions import action_size
from uav_secure_env.scenario import fsync_dir, read_json

from .fast_policy import FastPolicy, UnsupportedPolicyError

__all__ = ["TrainedAgent", "save_agent", "AgentError", "MODEL_FILE", "NORMALIZATION_FILE", "VECNORMALIZE_FILE",
           "SCENARIO_FILE", "SETTINGS_FILE", "POLICY_WEIGHTS_FILE", "POLICY_SPEC_FILE", "has_weights",
           "is_partial_folder", "agent_source", "read_agent_folder", "load_model", "plays_k",
           "load_vec_normalize"]

MODEL_FILE = "model.zip"
NORMALIZATION_FILE = "normalization.json"  # observation statistics used by predict()
VECNORMALIZE_FILE = "vecnormalize.pkl"  # SB3's full VecNormalize state, for --resume
SCENARIO_FILE = "scenario.json"
SETTINGS_FILE = "settings.json"
POLICY_WEIGHTS_FILE = "policy.safetensors"  # the weights-only format (agents.weights): the network's tensors
POLICY_SPEC_FILE = "policy.json"  # ... and what builds the network, as JSON
NORMALIZED_KEY = "normalized"  # settings.json: whether the agent was trained on normalised observations
K_MAX_KEY = "k_max"  # settings.json: the GDs a policy for any K is padded to (issue #24); absent: the scenario's K
AGENT_FILES = (MODEL_FILE, NORMALIZATION_FILE, VECNORMALIZE_FILE, SCENARIO_FILE, SETTINGS_FILE, POLICY_WEIGHTS_FILE,
               POLICY_SPEC_FILE)
#: A save goes to ``<folder>.tmp`` and is swapped in through ``<folder>.old``; neither is ever loaded as is.
TMP_SUFFIX, OLD_SUFFIX = ".tmp", ".old"
_MODELS = {"ppo": PPO, "sac": SAC}
_ALGOS = {PPO: "ppo", SAC: "sac"}
# what a damaged or foreign model.zip / vecnormalize.pkl raises inside SB3, torch, zipfile or pickle
_LOAD_ERRORS = (ValueError, KeyError, IndexError, AssertionError, AttributeError, TypeError, EOFError, RuntimeError,
                ImportError, zipfile.BadZipFile, pickle.UnpicklingError, OSError)


class AgentError(ValueError):
    """A missing or malformed agent folder."""


def is_partial_folder(folder: str | os.PathLike) -> bool:
    """True for the temporary folders of an agent save (``*.tmp``, ``*.old``), which are never loaded."""
    return Path(folder).name.endswith((TMP_SUFFIX, OLD_SUFFIX))


def has_weights(folder: Path) -> bool:
    """Whether ``folder`` holds the weights-only format (:mod:`agents.weights`: both files)."""
    return (folder / POLICY_WEIGHTS_FILE).is_file() and (folder / POLICY_SPEC_FILE).is_file()


def _siblings(folder: Path) -> tuple[Path, Path]:
    return folder.with_name(folder.name + TMP_SUFFIX), folder.with_name(folder.name + OLD_SUFFIX)


def _folder_path(folder) -> Path:
    """``folder`` as a Path; anything but a path (str or os.PathLike) is an :class:`AgentError` naming it."""
    if not isinstance(folder, (str, os.PathLike)):
        raise AgentError(f"agent folder: expected a path, got {type(folder).__name__}")
    return Path(folder)


def save_agent(folder: str | os.PathLike, model, vec_normalize: VecNormalize | None, scenario: Scenario,
               settings: dict[str, Any], extra: dict[str, bytes] | None = None,
               normalization: dict[str, Any] | None = None) -> Path:
    """Write ``folder`` with everything :meth:`TrainedAgent.load` needs, all or nothing.

    The agent is saved twice: SB3's ``model.zip`` and ``vecnormalize.pkl`` (to resume training; loading them
    unpickles) and the weights-only ``policy.safetensors`` + ``policy.json`` with ``normalization.json``
    (:mod:`agents.weights`; what :meth:`TrainedAgent.load` reads, running no code from the folder). The files are
    written into ``<folder>.tmp`` and flushed to disk; then the old folder is moved
    to ``<folder>.old``, the new one renamed into place and the old one deleted. A crash or a
    Ctrl-C at any point leaves either the previous complete folder or the new complete one (a load
    reads the complete copy, the next save finishes an interrupted swap); files in an existing folder that are not
    part of an agent (a learning curve, a report) are carried over. ``extra`` files (name: bytes) are written with
    the agent's, replacing earlier ones of those names (the JAX backend's training state). ``model`` may also be an
    :class:`agents.weights.PolicyModel` (a policy from another library, :func:`agents.weights.save_gaussian_mlp`):
    then only the weights-only files are written, with ``normalization`` (``mean``, ``var``, ``epsilon``,
    ``clip_obs``, as :meth:`TrainedAgent.normalize` applies them) as ``normalization.json``.
    """
    folder = _folder_path(folder)
    if is_partial_folder(folder):
        raise AgentError(f"agent folder {folder}: names ending in {TMP_SUFFIX} or {OLD_SUFFIX} are reserved for "
                         "unfinished saves")
    if folder.exists() and not folder.is_dir():
        raise AgentError(f"agent folder {folder}: exists and is not a folder")
    folder.parent.mkdir(parents=True, exist_ok=True)
    _finish_interrupted_swap(folder)
    tmp, old = _siblings(folder)
    if tmp.exists():
        shutil.rmtree(tmp)  # the remains of a save that was interrupted while writing
    tmp.mkdir()
    from .weights import save_policy

    if hasattr(model, "save"):
        model.save(tmp / MODEL_FILE)  # SB3's zip (pickles inside): what --resume reads to go on training
    save_policy(tmp, model.policy, _ALGOS.get(type(model)) or model.algo)  # what grading reads: no pickle
    if vec_normalize is not None:
        rms = vec_normalize.obs_rms
        normalization = {"mean": rms.mean.tolist(), "var": rms.var.tolist(), "count": float(rms.count),
                         "clip_obs": float(vec_normalize.clip_obs), "epsilon": float(vec_normalize.epsilon)}
        vec_normalize.save(tmp / VECNORMALIZE_FILE)
    if normalization is not None:
        (tmp / NORMALIZATION_FILE).write_text(json.dumps(normalization) + "\n")
    (tmp / SCENARIO_FILE).write_text(scenario.to_json() + "\n")
    settings = {**settings, NORMALIZED_KEY: normalization is not None}  # a lost normalization.json is then an error
    (tmp / SETTINGS_FILE).write_text(json.dumps(settings, indent=2, default=str) + "\n")
    for name, data in (extra or {}).items():
        (tmp / name).write_bytes(data)
    if folder.is_dir():
        for item in folder.iterdir():
            if item.name not in AGENT_FILES and not (tmp / item.name).exists():
                if item.is_dir():
                    shutil.copytree(item, tmp / item.name)
                elif item.is_file():
                    shutil.copy2(item, tmp / item.name)
    for item in tmp.iterdir():
        if item.is_file():
            _fsync_file(item)
    fsync_dir(tmp)
    if folder.exists():
        if old.exists():
            shutil.rmtree(old)
        os.replace(folder, old)
    os.replace(tmp, folder)
    fsync_dir(folder.parent)
    shutil.rmtree(old, ignore_errors=True)
    return folder


def _fsync_file(path: Path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def _finish_interrupted_swap(folder: Path) -> None:
    """Complete a save that stopped between its two renames (only the saving side changes folders)."""
    tmp, old = _siblings(folder)
    if not folder.exists() and old.is_dir():
        os.replace(tmp if tmp.is_dir() else old, folder)  # tmp is complete once old exists
    if folder.is_dir() and old.exists():
        shutil.rmtree(old, ignore_errors=True)


def agent_source(folder: str | os.PathLike) -> Path:
    """The folder to read for agent ``folder``; raises :class:`AgentError` if there is no agent there.

    Read-only: if a save was interrupted between its renames (``folder`` missing, ``folder.old``
    present) the completed new copy ``folder.tmp`` is read, or else the old one.
    """
    folder = _folder_path(folder)
    if is_partial_folder(folder):
        raise AgentError(f"agent folder {folder}: a temporary folder of an unfinished save; load "
                         f"{folder.with_name(folder.name.rsplit('.', 1)[0])} instead")
    tmp, old = _siblings(folder)
    if not folder.exists() and old.is_dir():
        folder = tmp if (tmp / SETTINGS_FILE).is_file() else old
    if not folder.exists():
        raise AgentError(f"agent folder {folder}: does not exist (train one with `python train.py`)")
    if not folder.is_dir():
        raise AgentError(f"agent folder {folder}: not a folder (an agent is a folder with {MODEL_FILE}, "
                         f"{SCENARIO_FILE} and {SETTINGS_FILE})")
    if not has_weights(folder) and not (folder / MODEL_FILE).is_file():
        raise AgentError(f"agent folder {folder}: no {POLICY_WEIGHTS_FILE} with {POLICY_SPEC_FILE} and no "
                         f"{MODEL_FILE} (train one with `python train.py`)")
    return folder


def read_agent_folder(folder: str | os.PathLike) -> tuple[Path, dict[str, Any], Scenario, dict | None]:
    """Check an agent folder and read its small files: ``(source folder, settings, scenario, normalization)``."""
    src = agent_source(folder)
    settings = read_json(src / SETTINGS_FILE, "agent settings", AgentError)
    if not isinstance(settings, dict):
        raise AgentError(f"agent settings file {src / SETTINGS_FILE}: expected a JSON object, got "
                         f"{type(settings).__name__}")
    algo = settings.get("algo")
    if not isinstance(algo, str) or algo not in _MODELS:
        raise AgentError(f"agent folder {folder}: settings.algo must be one of {sorted(_MODELS)}, got {algo!r}")
    try:
        scenario = Scenario.load(src / SCENARIO_FILE)
    except ScenarioError as exc:
        raise AgentError(str(exc)) from None  # names the file, the field and its range
    if "env_config" in settings:
        settings = {**settings, "env_config": _check_env_config(settings["env_config"], src / SETTINGS_FILE)}
    # folders saved before the key: trained normalised where SB3's VecNormalize state was saved beside it
    normalized = settings.get(NORMALIZED_KEY, (src / VECNORMALIZE_FILE).exists())
    if normalized is not True and normalized is not False:
        raise AgentError(f"agent settings file {src / SETTINGS_FILE}: {NORMALIZED_KEY} must be true or false, got "
                         f"{normalized!r}")
    if normalized and not (src / NORMALIZATION_FILE).exists():
        raise AgentError(f"agent folder {folder}: {NORMALIZATION_FILE} is missing; the agent was trained on normalised "
                         f"observations and plays wrongly without its statistics (copy the folder whole)")
    if not normalized and (src / NORMALIZATION_FILE).exists():
        raise AgentError(f"agent folder {folder}: {NORMALIZATION_FILE} is present but settings.{NORMALIZED_KEY} is "
                         "false; remove one of them")
    k_max = settings.get(K_MAX_KEY)
    if k_max is not None and (isinstance(k_max, bool) or not isinstance(k_max, int) or not
                              scenario.n_gds <= k_max <= 64):
        raise AgentError(f"agent settings file {src / SETTINGS_FILE}: {K_MAX_KEY} must be an integer from the K = "
                         f"{scenario.n_gds} of scenario.json to 64 (the GDs the policy is padded to), got {k_max!r}")
    norm = None
    if normalized:
        norm = _check_normalization(read_json(src / NORMALIZATION_FILE, "agent normalization", AgentError),
                                    src / NORMALIZATION_FILE, k_max or scenario.n_gds, _residual(settings),
                                    _scenario_block(settings))
    return src, settings, scenario, norm


def _check_env_config(value, path: Path) -> dict:
    """``settings.env_config``: the EnvConfig the agent was trained in (its fields, validated)."""
    if not isinstance(value, dict):
        raise AgentError(f"agent settings file {path}: env_config must be a JSON object of EnvConfig fields, got "
                         f"{type(value).__name__}")
    try:
        return dataclasses.asdict(EnvConfig().replace(**value))
    except (TypeError, ValueError) as exc:
        raise AgentError(f"agent settings file {path}: env_config: {exc}") from None


def plays_k(n_gds: int, trained_k: int | None, k_max: int | None = None) -> bool:
    """Whether a policy trained for ``trained_k`` GDs (None: any) and padded to ``k_max`` (None: not padded) plays a
    scenario of ``n_gds`` GDs: a padded one any K from 1 to ``k_max``, another only its own K."""
    if k_max is not None:
        return 1 <= n_gds <= k_max
    return trained_k is None or n_gds == trained_k


def observation_size(n_gds: int, residual: bool = False, scenario: bool = False) -> int:
    """The observation size for K GDs (with the heuristic's entries of ``EnvConfig.residual_to``; with those of
    ``EnvConfig.observe_scenario``)."""
    return max(s.stop for s in observation_layout(n_gds, residual, scenario).values())


def _residual(settings: dict) -> bool:
    """Whether an agent folder's settings say it was trained with ``residual_to`` (its observation has the entries)."""
    return (settings.get("env_config") or {}).get("residual_to", "none") != "none"


def _scenario_block(settings: dict) -> bool:
    """Whether an agent folder's settings say it was trained with ``observe_scenario``."""
    return bool((settings.get("env_config") or {}).get("observe_scenario", False))


def _check_normalization(norm, path: Path, n_gds: int, residual: bool = False, scenario: bool = False) -> dict:
    size = observation_size(n_gds, residual, scenario)
    if not isinstance(norm, dict):
        raise AgentError(f"agent normalization file {path}: expected a JSON object, got {type(norm).__name__}")
    missing = [k for k in ("mean", "var", "epsilon", "clip_obs") if k not in norm]
    if missing:
        raise AgentError(f"agent normalization file {path}: missing keys {missing}")
    for key in ("mean", "var"):
        values = norm[key]
        if not isinstance(values, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                   for v in values):  # "1.5" would pass np.asarray(dtype=float)
            raise AgentError(f"agent normalization file {path}: {key} must be a list of numbers")
        arr = np.asarray(values, dtype=float)
        if arr.shape != (size,):
            raise AgentError(f"agent normalization file {path}: {key} must have {size} entries, the observation "
                             f"size for K = {n_gds} GDs in scenario.json; got shape {list(arr.shape)} (a folder "
                             "trained for another K, or a damaged file)")
        if not np.all(np.isfinite(arr)) or (key == "var" and np.any(arr < 0)):
            raise AgentError(f"agent normalization file {path}: {key} must be finite" +
                             (" and >= 0" if key == "var" else ""))
    for key in ("epsilon", "clip_obs"):
        value = norm[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise AgentError(f"agent normalization file {path}: {key} must be a finite number > 0, got {value!r}")
    return norm


def load_model(src: Path, algo: str, scenario: Scenario, residual: bool = False, scenario_block: bool = False,
               k_max: int | None = None, **kwargs):
    """SB3's ``load`` of ``src/model.zip`` as ``algo``, with a damaged or mismatched file as :class:`AgentError`
    (``residual``, ``scenario_block``: trained with ``EnvConfig.residual_to``, ``observe_scenario``, whose observation
    is longer; ``k_max``: a policy padded to that many GDs)."""
    path = src / MODEL_FILE
    try:
        model = _MODELS[algo].load(path, device="cpu", **kwargs)
    except _LOAD_ERRORS as exc:
        raise AgentError(f"agent model {path}: cannot load it as a {algo.upper()} model "
                         f"({type(exc).__name__}: {_first_line(exc)})") from None
    k = k_max or scenario.n_gds
    obs, act = observation_size(k, residual, scenario_block), action_size(k)
    if model.observation_space.shape != (obs,) or model.action_space.shape != (act,):
        raise AgentError(f"agent model {path}: built for observations {model.observation_space.shape} and actions "
                         f"{model.action_space.shape}, but the scenario has K = {scenario.n_gds} GDs "
                         f"(observations ({obs},), actions ({act},)): a folder trained for another K")
    return model


def load_vec_normalize(src: Path, venv) -> VecNormalize:
    """SB3's ``VecNormalize.load`` of ``src/vecnormalize.pkl`` around ``venv``, errors as :class:`AgentError`."""
    path = src / VECNORMALIZE_FILE
    try:
        return VecNormalize.load(str(path), venv)
    except _LOAD_ERRORS as exc:
        raise AgentError(f"agent normalization {path}: cannot load it ({type(exc).__name__}: "
                         f"{_first_line(exc)})") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else "damaged file"


class TrainedAgent:
    """Plays like SB3's ``predict`` on raw environment observations, normalising them as in training.

    A deterministic ``predict`` goes through :class:`agents.fast_policy.FastPolicy` (built at the first call,
    again if ``model.policy`` or ``fast_backend`` changes): with ``fast_backend = "torch"``, the default, the
    same actions as SB3's ``predict`` bit for bit, several times faster; ``"numpy"`` is faster still
    and equal to float32 rounding; None uses SB3's ``predict``. It reads the model's current weights, so a
    :meth:`from_training` view of a model that keeps training plays its latest weights. A policy FastPolicy
    does not support plays through SB3's ``predict`` (warning once, the reason in ``fast_path_error``), as
    does ``deterministic=False``.
    """

    #: FastPolicy's backend for deterministic actions ("torch", "numpy"), or None for SB3's predict
    fast_backend: str | None = "torch"

    def __init__(self, model, scenario: Scenario, settings: dict[str, Any], normalization: dict | None = None,
                 folder: Path | None = None):
        self.model, self.scenario, self.settings, self.folder = model, scenario, settings, folder
        self._fast, self._fast_for, self.fast_path_error = None, None, None
        self._pads: dict[int, tuple | None] = {}  # observation size -> its padding (k_max agents)
        self._norm = None
        if normalization is not None:
            self._norm = (np.asarray(normalization["mean"]), np.sqrt(np.asarray(normalization["var"]) +
                                                                       normalization["epsilon"]),
                          normalization["clip_obs"])

    @classmethod
    def from_training(cls, model, vec_normalize: VecNormalize | None, scenario: Scenario,
                      settings: dict[str, Any]) -> "TrainedAgent":
        """A view of a model being trained (its current normalisation statistics)."""
        norm = None
        if vec_normalize is not None:
            rms = vec_normalize.obs_rms
            norm = {"mean": rms.mean.copy(), "var": rms.var.copy(), "epsilon": vec_normalize.epsilon,
                    "clip_obs": vec_normalize.clip_obs}
        return cls(model, scenario, settings, norm)

    @classmethod
    def load(cls, folder: str | os.PathLike, trust_pickle: bool = False) -> "TrainedAgent":
        """Load a saved agent; a missing, damaged or mismatched file raises :class:`AgentError` naming it.

        By default it reads the weights-only files (:mod:`agents.weights`) and JSON, never a pickle: a folder's code
        never runs, and ``model`` is an :class:`agents.weights.PolicyModel` (the policy, for playing). With
        ``trust_pickle`` it reads SB3's ``model.zip`` where there is one (``model`` is then the whole SB3 model, its
        hyperparameters and optimiser included); SB3's ``load`` unpickles entries of the zip, which runs any code
        they hold. A folder with only a ``model.zip`` is refused without it; ``python -m agents.weights FOLDER
        --trust-pickle`` converts such a folder once.
        """
        from .weights import load_policy

        src, settings, scenario, norm = read_agent_folder(folder)
        if has_weights(src) and not (trust_pickle and (src / MODEL_FILE).is_file()):
            env_config = settings.get("env_config")
            model = load_policy(src, settings["algo"], scenario, None if env_config is None else
                                EnvConfig().replace(**env_config), settings.get("num_timesteps"))
        elif trust_pickle:
            model = load_model(src, settings["algo"], scenario, _residual(settings), _scenario_block(settings),
                               settings.get(K_MAX_KEY))
        else:
            raise AgentError(f"agent folder {folder}: only SB3's {MODEL_FILE}, which runs code when it is loaded (it "
                             f"unpickles); if you trust it, convert it once with `python -m agents.weights {folder} "
                             f"--trust-pickle`, or load it with --trust-pickle (trust_pickle=True)")
        return cls(model, scenario, settings, norm, Path(folder))

    @property
    def env_config(self) -> EnvConfig | None:
        """The environment configuration the agent was trained in (``settings.env_config``), which it is
        played in; None for agents saved before it was recorded (they trained in the default)."""
        value = self.settings.get("env_config")
        return None if value is None else EnvConfig().replace(**value)

    @property
    def k_max(self) -> int | None:
        """The GDs the policy is padded to (``settings.k_max``: it plays any K up to it), or None (its scenario's K)."""
        return self.settings.get(K_MAX_KEY)

    def plays(self, n_gds: int) -> bool:
        """Whether the agent plays scenarios of ``n_gds`` GDs: its own K, or any up to ``k_max`` (:func:`plays_k`)."""
        return plays_k(n_gds, self.scenario.n_gds, self.k_max)

    def _padding(self, size: int) -> tuple[int, np.ndarray, np.ndarray] | None:
        """For an observation of ``size`` entries that must be padded to ``k_max`` GDs: the padded size, where its
        entries go in the padded observation (:func:`uav_secure_env.transition.pad_index`) and which padded action
        entries are its own (``unpad_action``'s), made once per K."""
        if self.k_max is None:
            return None
        if size not in self._pads:
            from uav_secure_env.transition import pad_index, unpad_action

            flags = {"residual": _residual(self.settings), "scenario": _scenario_block(self.settings)}
            k = next((k for k in range(1, self.k_max + 1) if observation_size(k, **flags) == size), None)
            if k is None:
                raise ValueError(f"observation: {size} entries is no environment's of 1 to k_max = {self.k_max} GDs")
            own = unpad_action(np.arange(action_size(self.k_max)), k, self.k_max)
            self._pads[size] = None if k == self.k_max else (observation_size(self.k_max, **flags),
                                                             pad_index(k, self.k_max, **flags), own)
        return self._pads[size]

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self._norm is None:
            return obs
        mean, std, clip = self._norm
        return np.clip((np.asarray(obs, dtype=np.float64) - mean) / std, -clip, clip).astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        padding = self._padding(np.shape(observation)[-1])
        if padding is not None:  # a smaller K's observation, as the padded environment shows it (padded_env)
            from uav_secure_env.transition import pad_placed

            padded_size, into, own = padding
            padded = pad_placed(np.asarray(observation, dtype=np.float32), into, padded_size)
            action, state = self._predict(padded, state, episode_start, deterministic)
            return action[..., own], state
        return self._predict(observation, state, episode_start, deterministic)

    def _predict(self, observation, state, episode_start, deterministic: bool):
        fast = self._fast_policy() if deterministic else None
        if fast is not None:  # an MLP policy has no state: SB3 hands ``state`` back as given
            return fast(self.normalize(observation)), state
        return self.model.predict(self.normalize(observation), state=state, episode_start=episode_start,
                                  deterministic=deterministic)

    def warm_up(self, observation) -> None:
        """One deterministic call, untimed, so that the first timed decision holds no one-off set-up (the fast
        path's construction, torch's first call); it changes no state."""
        self.predict(observation, deterministic=True)

    def _fast_policy(self):
        """The FastPolicy of ``model.policy`` for ``fast_backend``, or None (no backend, or not supported)."""
        policy, backend = self.model.policy, self.fast_backend
        if self._fast_for is None or self._fast_for[0] is not policy or self._fast_for[1] != backend:
            self._fast, self._fast_for, self.fast_path_error = None, (policy, backend), None
            if backend is not None and hasattr(policy, "mean_action"):  # the GD-set policy's own (agents.gd_set)
                self._fast = policy.mean_action
            elif backend is not None:
                try:
                    self._fast = FastPolicy(policy, backend)
                except UnsupportedPolicyError as exc:
                    self.fast_path_error = str(exc)
                    warnings.warn(f"TrainedAgent: deterministic actions through SB3's predict: {exc}",
                                  RuntimeWarning, stacklevel=3)
        return self._fast
