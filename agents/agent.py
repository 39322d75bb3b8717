"""A saved agent: one folder with the model, its normalisation, the scenario and the training settings."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.vec_env import VecNormalize

from uav_secure_env import Scenario
from uav_secure_env.scenario import atomic_write_text, read_json

__all__ = ["TrainedAgent", "save_agent", "AgentError", "MODEL_FILE", "NORMALIZATION_FILE"]

MODEL_FILE = "model.zip"
NORMALIZATION_FILE = "normalization.json"  # observation statistics used by predict()
VECNORMALIZE_FILE = "vecnormalize.pkl"  # SB3's full VecNormalize state, for --resume
SCENARIO_FILE = "scenario.json"
SETTINGS_FILE = "settings.json"
_MODELS = {"ppo": PPO, "sac": SAC}


class AgentError(ValueError):
    """A missing or malformed agent folder."""


def save_agent(folder: str | os.PathLike, model, vec_normalize: VecNormalize | None, scenario: Scenario,
               settings: dict[str, Any]) -> Path:
    """Write ``folder`` with everything :meth:`TrainedAgent.load` needs; every file is written atomically."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / ".model.tmp.zip"
    model.save(tmp)
    os.replace(tmp, folder / MODEL_FILE)
    if vec_normalize is not None:
        rms = vec_normalize.obs_rms
        norm = {"mean": rms.mean.tolist(), "var": rms.var.tolist(), "count": float(rms.count),
                "clip_obs": float(vec_normalize.clip_obs), "epsilon": float(vec_normalize.epsilon)}
        atomic_write_text(folder / NORMALIZATION_FILE, json.dumps(norm) + "\n")
        tmp_pkl = folder / f".{VECNORMALIZE_FILE}.tmp"
        vec_normalize.save(tmp_pkl)
        os.replace(tmp_pkl, folder / VECNORMALIZE_FILE)
    scenario.save(folder / SCENARIO_FILE)
    atomic_write_text(folder / SETTINGS_FILE, json.dumps(settings, indent=2, default=str) + "\n")
    return folder


class TrainedAgent:
    """Plays like SB3's ``predict`` on raw environment observations, normalising them as in training."""

    def __init__(self, model, scenario: Scenario, settings: dict[str, Any], normalization: dict | None = None,
                 folder: Path | None = None):
        self.model, self.scenario, self.settings, self.folder = model, scenario, settings, folder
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
    def load(cls, folder: str | os.PathLike) -> "TrainedAgent":
        folder = Path(folder)
        if not (folder / MODEL_FILE).is_file():
            raise AgentError(f"agent folder {folder}: no {MODEL_FILE} (train one with `python train.py`)")
        settings = read_json(folder / SETTINGS_FILE, "agent settings", AgentError)
        algo = settings.get("algo")
        if algo not in _MODELS:
            raise AgentError(f"agent folder {folder}: settings.algo must be one of {sorted(_MODELS)}, got {algo!r}")
        scenario = Scenario.load(folder / SCENARIO_FILE)
        norm = read_json(folder / NORMALIZATION_FILE, "agent normalization", AgentError) if (
            folder / NORMALIZATION_FILE).exists() else None
        model = _MODELS[algo].load(folder / MODEL_FILE, device="cpu")
        return cls(model, scenario, settings, norm, folder)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self._norm is None:
            return obs
        mean, std, clip = self._norm
        return np.clip((np.asarray(obs, dtype=np.float64) - mean) / std, -clip, clip).astype(np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self.model.predict(self.normalize(observation), state=state, episode_start=episode_start,
                                  deterministic=deterministic)
