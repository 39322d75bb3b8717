"""Training callbacks: grade the deterministic policy against BCD, keep the best model, log the curve."""

from __future__ import annotations

import csv
import io
import json
import os
import time
from abc import abstractmethod
from collections.abc import Callable
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

from uav_secure_env import Scenario
from uav_secure_env.scenario import atomic_write_text

from .agent import TrainedAgent, save_agent
from .evaluation import grade_on_suite, play

__all__ = ["BCDEvalCallback", "SuiteEvalCallback", "LEARNING_CURVE_FILE"]

LEARNING_CURVE_FILE = "learning_curve.csv"
_FIELDS = ("timesteps", "wall_s", "return", "asse", "asse_exact", "ratio_to_bcd", "feasible")


class _GradingCallback(BaseCallback):
    """Every ``eval_freq`` environment steps, call :meth:`evaluate` (which grades the policy, appends a row to
    ``run_dir/learning_curve.csv`` with ``fields`` and keeps ``run_dir/best``); the plumbing both graders share."""

    def __init__(self, eval_freq: int, run_dir: Path, settings: dict, fields: tuple[str, ...],
                 rank_of: Callable[[dict], tuple], lowest_rank: tuple, restore_best: bool, verbose: int = 0):
        """``rank_of`` reads the rank back from a saved ``best_eval`` dict (a resumed run keeps its best/)."""
        super().__init__(verbose)
        self.eval_freq, self.run_dir = max(int(eval_freq), 1), Path(run_dir)
        self.settings, self.fields = settings, fields
        self.best_rank = lowest_rank
        self._fresh = not restore_best  # a fresh run starts a new learning curve; a resumed one appends
        if restore_best:  # a resumed run keeps its best/ unless it does better
            self.best_rank = _saved_rank(self.run_dir / "best", rank_of, lowest_rank)
        self._last = None
        self._start = time.perf_counter()
        self.curve = self.run_dir / LEARNING_CURVE_FILE

    @abstractmethod
    def evaluate(self) -> dict:
        """Grade the policy, :meth:`_record` the row and :meth:`_keep_if_best`; return the row."""

    def _init_callback(self) -> None:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        _prepare_curve(self.curve, fresh=self._fresh, fields=self.fields,
                       resumed_at=None if self._fresh else int(self.num_timesteps))
        self._last = self.num_timesteps

    def _vec_normalize(self) -> VecNormalize | None:
        env = self.model.get_env()
        return env if isinstance(env, VecNormalize) else None

    def _record(self, row: dict, logged: tuple[str, ...], feasible: float) -> None:
        """Append ``row`` to the learning curve and log ``logged`` and ``eval/feasible`` (``feasible``: 1.0 or 0.0 for
        one scenario, the fraction of feasible plans for a suite) to TensorBoard."""
        _append_row(self.curve, [row[f] for f in self.fields])
        for key in logged:
            self.logger.record(f"eval/{key}", row[key])
        self.logger.record("eval/feasible", float(feasible))

    def _keep_if_best(self, rank: tuple, scenario: Scenario, best_eval: dict) -> None:
        if rank > self.best_rank:
            self.best_rank = rank
            save_agent(self.run_dir / "best", self.model, self._vec_normalize(), scenario,
                       {**self.settings, "num_timesteps": int(self.num_timesteps), "best_eval": best_eval})

    def _elapsed(self) -> float:
        return round(time.perf_counter() - self._start, 2)

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.eval_freq:
            self._last = self.num_timesteps
            self.evaluate()
        return True


class BCDEvalCallback(_GradingCallback):
    """Every ``eval_freq`` environment steps, play the deterministic policy and compare it with BCD.

    Logs ``eval/asse``, ``eval/ratio_to_bcd``, ``eval/return`` and ``eval/feasible`` (1.0 when the plan
    meets every constraint, else 0.0) to TensorBoard, appends a row
    to ``learning_curve.csv`` in ``run_dir`` and saves the agent to ``run_dir/best`` whenever it
    improves: a plan that meets every constraint beats any that does not, then the episode return
    (ASSE minus penalties) decides.
    """

    def __init__(self, scenario: Scenario, bcd_asse: float, eval_freq: int, run_dir: Path, settings: dict,
                 verbose: int = 0, restore_best: bool = False):
        self.scenario, self.bcd_asse = scenario, bcd_asse
        super().__init__(eval_freq, run_dir, settings, _FIELDS, lambda b: (bool(b["feasible"]), float(b["return"])),
                         (False, float("-inf")), restore_best, verbose)

    def evaluate(self) -> dict:
        agent = TrainedAgent.from_training(self.model, self._vec_normalize(), self.scenario, self.settings)
        episode = play(agent, self.scenario)
        row = {"timesteps": self.num_timesteps, "wall_s": self._elapsed(),
               "return": episode.episode_return, "asse": episode.score.asse, "asse_exact": episode.score.asse_exact,
               "ratio_to_bcd": episode.score.asse / self.bcd_asse if self.bcd_asse > 0 else float("nan"),
               "feasible": episode.score.feasible}
        self._record(row, ("asse", "ratio_to_bcd", "return"), 1.0 if episode.score.feasible else 0.0)
        rank = (episode.score.feasible, episode.episode_return)  # any feasible plan beats every infeasible one
        self._keep_if_best(rank, self.scenario, {"feasible": bool(rank[0]), "return": float(rank[1])})
        return row


_SUITE_FIELDS = ("timesteps", "wall_s", "feasible_fraction", "score", "mean_ratio_all", "ratio_to_bcd", "feasible")


class SuiteEvalCallback(_GradingCallback):
    """Every ``eval_freq`` steps, grade the deterministic policy on every scenario of a validation suite.

    For a policy trained over the scenario distribution (``train.py --randomize``). Each grading plays
    one episode per scenario against that scenario's BCD ASSE (:func:`~agents.evaluation.grade_on_suite`)
    and appends to ``learning_curve.csv``: the fraction of feasible plans, the ``score`` (mean ratio to
    BCD with 0 for an infeasible plan), the mean ratio of all plans, and, for the learning-curve
    figure, ``ratio_to_bcd`` (= score) and ``feasible`` (every plan feasible). TensorBoard gets
    ``eval/feasible_fraction``, ``eval/score``, ``eval/mean_ratio_all`` and ``eval/feasible`` (the fraction of
    feasible plans, the same tag as a single scenario's 1.0/0.0). ``run_dir/best`` keeps
    the policy feasible on the most scenarios and, among those, with the best score.
    """

    def __init__(self, base: Scenario, scenarios: dict[str, Scenario], bcd_asse: dict[str, float], eval_freq: int,
                 run_dir: Path, settings: dict, verbose: int = 0, restore_best: bool = False):
        self.base, self.scenarios, self.bcd_asse = base, scenarios, bcd_asse
        super().__init__(eval_freq, run_dir, settings, _SUITE_FIELDS,
                         lambda b: (int(b["suite_feasible"]), float(b["score"])), (-1, float("-inf")), restore_best,
                         verbose)

    def evaluate(self) -> dict:
        agent = TrainedAgent.from_training(self.model, self._vec_normalize(), self.base, self.settings)
        grade = grade_on_suite(agent, self.scenarios, self.bcd_asse)
        n = len(self.scenarios)
        row = {"timesteps": self.num_timesteps, "wall_s": self._elapsed(), "feasible_fraction": grade.n_feasible / n,
               "score": grade.score, "mean_ratio_all": grade.mean_all, "ratio_to_bcd": grade.score,
               "feasible": grade.n_feasible == n}
        self._record(row, ("feasible_fraction", "score", "mean_ratio_all"), grade.n_feasible / n)
        self._keep_if_best(grade.rank, self.base, {"suite_feasible": grade.n_feasible, "suite_size": n,
                                                    "score": grade.score, "feasible": grade.n_feasible == n})
        return row


def _saved_rank(folder: Path, rank_of: Callable[[dict], tuple], lowest: tuple) -> tuple:
    """``rank_of`` of the ``best_eval`` stored in ``folder/settings.json`` by a best/ save, or ``lowest``."""
    try:
        return rank_of(json.loads((folder / "settings.json").read_text())["best_eval"])
    except (OSError, ValueError, KeyError, TypeError):
        return lowest


def _prepare_curve(curve: Path, fresh: bool, fields: tuple[str, ...] = _FIELDS, resumed_at: int | None = None) -> None:
    """Create the CSV with its header (atomically; anew for a ``fresh`` run), or cut a partial last line.

    A run resumed at step ``resumed_at`` also drops the rows of later steps: they graded a policy that the
    interrupted run never saved (its checkpoint is at the last update), and the resumed run grades those steps
    again, so each step keeps one row.
    """
    data = b"" if fresh or not curve.exists() else curve.read_bytes()
    if b"\n" not in data:  # new, empty, or cut inside the header
        atomic_write_text(curve, ",".join(fields) + "\n")
        return
    lines = data[: data.rfind(b"\n") + 1].decode("utf-8", errors="replace").splitlines(keepends=True)
    if resumed_at is not None:
        kept = [lines[0]] + [line for line in lines[1:] if not _later(line, resumed_at)]
        if len(kept) < len(lines):
            atomic_write_text(curve, "".join(kept))
            return
    if not data.endswith(b"\n"):
        with open(curve, "r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)


def _later(line: str, step: int) -> bool:
    """Whether a learning-curve row is of a step after ``step`` (a malformed row is kept, as the reader skips it)."""
    try:
        return int(line.split(",", 1)[0]) > step
    except ValueError:
        return False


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
