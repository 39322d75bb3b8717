"""Training callbacks: grade the deterministic policy against BCD, keep the best model, log the curve."""

from __future__ import annotations

import csv
import io
import json
import os
import time
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

from uav_secure_env import Scenario
from uav_secure_env.scenario import atomic_write_text

from .agent import TrainedAgent, save_agent
from .evaluation import play

__all__ = ["BCDEvalCallback", "LEARNING_CURVE_FILE"]

LEARNING_CURVE_FILE = "learning_curve.csv"
_FIELDS = ("timesteps", "wall_s", "return", "asse", "asse_exact", "ratio_to_bcd", "feasible")


class BCDEvalCallback(BaseCallback):
    """Every ``eval_freq`` environment steps, play the deterministic policy and compare it with BCD.

    Logs ``eval/asse``, ``eval/ratio_to_bcd`` and ``eval/return`` to TensorBoard, appends a row
    to ``learning_curve.csv`` in ``run_dir`` and saves the agent to ``run_dir/best`` whenever it
    improves: a plan that meets every constraint beats any that does not, then the episode return
    (ASSE minus penalties) decides.
    """

    def __init__(self, scenario: Scenario, bcd_asse: float, eval_freq: int, run_dir: Path, settings: dict,
                 verbose: int = 0, restore_best: bool = False):
        super().__init__(verbose)
        self.scenario, self.bcd_asse, self.eval_freq = scenario, bcd_asse, max(int(eval_freq), 1)
        self.run_dir, self.settings = Path(run_dir), settings
        self.best_rank: tuple[bool, float] = (False, float("-inf"))
        self._fresh = not restore_best  # a fresh run starts a new learning curve; a resumed one appends
        if restore_best:  # a resumed run keeps its best/ unless it does better
            self.best_rank = _saved_rank(self.run_dir / "best")
        self._last = None
        self._start = time.perf_counter()
        self.curve = self.run_dir / LEARNING_CURVE_FILE

    def _init_callback(self) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        _prepare_curve(self.curve, fresh=self._fresh)
        self._last = self.num_timesteps

    def _vec_normalize(self) -> VecNormalize | None:
        env = self.model.get_env()
        return env if isinstance(env, VecNormalize) else None

    def evaluate(self) -> dict:
        agent = TrainedAgent.from_training(self.model, self._vec_normalize(), self.scenario, self.settings)
        episode = play(agent, self.scenario)
        row = {"timesteps": self.num_timesteps, "wall_s": round(time.perf_counter() - self._start, 2),
               "return": episode.episode_return, "asse": episode.score.asse, "asse_exact": episode.score.asse_exact,
               "ratio_to_bcd": episode.score.asse / self.bcd_asse if self.bcd_asse > 0 else float("nan"),
               "feasible": episode.score.feasible}
        _append_row(self.curve, [row[f] for f in _FIELDS])
        for key in ("asse", "ratio_to_bcd", "return"):
            self.logger.record(f"eval/{key}", row[key])
        rank = (episode.score.feasible, episode.episode_return)  # any feasible plan beats every infeasible one
        if rank > self.best_rank:
            self.best_rank = rank
            save_agent(self.run_dir / "best", self.model, self._vec_normalize(), self.scenario,
                       {**self.settings, "num_timesteps": int(self.num_timesteps),
                        "best_eval": {"feasible": bool(rank[0]), "return": float(rank[1])}})
        return row

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.eval_freq:
            self._last = self.num_timesteps
            self.evaluate()
        return True


def _saved_rank(folder: Path) -> tuple[bool, float]:
    """The (feasible, return) rank stored in ``folder/settings.json`` by a best/ save, or the lowest rank."""
    try:
        best = json.loads((folder / "settings.json").read_text())["best_eval"]
        return bool(best["feasible"]), float(best["return"])
    except (OSError, ValueError, KeyError, TypeError):
        return False, float("-inf")


def _prepare_curve(curve: Path, fresh: bool) -> None:
    """Create the CSV with its header (atomically; anew for a ``fresh`` run), or cut a partial last line."""
    data = b"" if fresh or not curve.exists() else curve.read_bytes()
    if b"\n" not in data:  # new, empty, or cut inside the header
        atomic_write_text(curve, ",".join(_FIELDS) + "\n")
    elif not data.endswith(b"\n"):
        with open(curve, "r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)


def _append_row(curve: Path, values: list) -> None:
    """Append one whole CSV line with a single write (a crash can only lose the line, never split one)."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(values)
    fd = os.open(curve, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        os.write(fd, buf.getvalue().encode("utf-8"))
        os.fsync(fd)
    finally:
        os.close(fd)
