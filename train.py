"""Train a PPO or SAC agent on DualUAVSecure-v0 and grade it against the BCD benchmark policy.

    python train.py                      # PPO, paper scenario, default budget, report against BCD
    python train.py --algo sac --seed 1  # SAC
    python train.py --quick              # about a minute, for trying things out
    python train.py --resume runs/ppo-seed0/checkpoints/latest

A run folder (``--out``, default ``runs/<algo>-seed<seed>``) receives: ``best/`` and ``final/``
(saved agents: model, normalisation, scenario, settings), ``checkpoints/latest`` (overwritten
every ``--checkpoint-freq`` steps and on Ctrl-C or SIGTERM), ``learning_curve.csv`` (deterministic
ASSE against BCD over training), TensorBoard logs in ``tb/``, and ``report.md`` / ``summary.json``
with the final comparison against BCD.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecNormalize

from agents.agent import VECNORMALIZE_FILE, TrainedAgent, save_agent
from agents.callbacks import BCDEvalCallback
from agents.config import config_for
from agents.evaluation import play
from agents.factory import make_vec_env
from solvers import BCDPolicy, solve
from uav_secure_env.cli import load_scenario, run_cli
from uav_secure_env.scenario import atomic_write_text


@dataclass
class Args:
    """Command-line arguments (each is a ``--flag``; underscores become dashes)."""

    algo: str = "ppo"
    """algorithm: ppo or sac"""
    total_timesteps: int = 1_000_000
    """environment steps to train for (all environments together)"""
    seed: int = 0
    """seed of the environments (seed + rank), the networks and the evaluation"""
    n_envs: int = 8
    """parallel environments (PPO; SAC uses 1)"""
    scenario: str | None = None
    """scenario JSON (default: the paper's Table III)"""
    out: str | None = None
    """run folder (default: runs/<algo>-seed<seed>)"""
    resume: str | None = None
    """agent or checkpoint folder to continue from (its step count carries on)"""
    quick: bool = False
    """a run of about a minute: 20,000 steps, frequent evaluation"""
    eval_freq: int = 20_000
    """environment steps between deterministic evaluations against BCD"""
    checkpoint_freq: int = 50_000
    """environment steps between checkpoints"""
    torch_threads: int = 1
    """torch CPU threads (1 is fastest on a small shared machine)"""


def parse_args(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    docs = _field_docs()
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            parser.add_argument(flag, action="store_true", help=docs[f.name])
        else:
            kind = int if f.type in ("int", int) else str
            suffix = "" if f.default is None else f" (default: {f.default})"
            parser.add_argument(flag, type=kind, default=f.default, help=docs[f.name] + suffix)
    args = Args(**vars(parser.parse_args(argv)))
    if args.algo not in ("ppo", "sac"):
        raise ValueError(f"--algo: must be ppo or sac, got {args.algo!r}")
    for name in ("total_timesteps", "n_envs", "eval_freq", "checkpoint_freq", "torch_threads"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')}: must be >= 1, got {getattr(args, name)}")
    if args.resume and not (Path(args.resume) / "model.zip").is_file():
        raise ValueError(f"--resume {args.resume}: no model.zip there (point it at a checkpoint or agent folder)")
    if args.quick:
        args.total_timesteps, args.eval_freq, args.checkpoint_freq = 20_000, 5_000, 10_000
    if args.algo == "sac":
        args.n_envs = 1
    return args


def _field_docs() -> dict[str, str]:
    """The docstring under each field of Args (CleanRL style), read from this file's source."""
    import ast

    tree = ast.parse(Path(__file__).read_text())
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Args")
    docs, last = {}, None
    for node in cls.body:
        if isinstance(node, ast.AnnAssign):
            last = node.target.id
        elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and last:
            docs[last] = node.value.value
            last = None
    return docs


class CheckpointEvery(BaseCallback):
    """Save the agent to ``folder`` every ``freq`` steps (overwriting: the latest is what resume needs)."""

    def __init__(self, folder: Path, freq: int, scenario, settings: dict):
        super().__init__()
        self.folder, self.freq, self.scenario, self.settings = folder, freq, scenario, settings
        self._last = 0

    def _on_training_start(self) -> None:
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.freq:
            self._last = self.num_timesteps
            save_checkpoint(self.model, self.folder, self.scenario, self.settings)
        return True


def save_checkpoint(model, folder: Path, scenario, settings: dict) -> None:
    env = model.get_env()
    save_agent(folder, model, env if isinstance(env, VecNormalize) else None, scenario,
               {**settings, "num_timesteps": int(model.num_timesteps)})


def build_model(args: Args, scenario, run_dir: Path):
    cfg = config_for(args.algo)
    venv = make_vec_env(scenario, args.n_envs, args.seed, gamma=cfg.gamma)
    algo_cls = PPO if args.algo == "ppo" else SAC
    if args.resume:
        folder = Path(args.resume)
        if (folder / VECNORMALIZE_FILE).is_file():
            venv = VecNormalize.load(str(folder / VECNORMALIZE_FILE), venv.venv)
        model = algo_cls.load(folder / "model.zip", env=venv, device="cpu", tensorboard_log=str(run_dir / "tb"))
        return model, cfg
    model = algo_cls("MlpPolicy", venv, seed=args.seed, device="cpu", tensorboard_log=str(run_dir / "tb"),
                     verbose=0, **cfg.sb3_kwargs())
    return model, cfg


def report(run_dir: Path, scenario, bcd, agents: dict[str, TrainedAgent], args: Args, train_s: float) -> str:
    """The comparison table against BCD; written to report.md and summary.json."""
    rows = {"bcd": play(BCDPolicy(bcd), scenario)}
    rows.update({name: play(agent, scenario) for name, agent in agents.items()})
    lines = [f"# {args.algo.upper()} against BCD", "",
             f"Scenario: {args.scenario or 'paper default'}; seed {args.seed}; {train_s / 60:.1f} min of training.", "",
             "| policy | ASSE (bps/Hz) | % of BCD | exact-SE ASSE | % of BCD (exact) | feasible | violations |",
             "|---|---|---|---|---|---|---|"]
    summary = {}
    for name, ep in rows.items():
        ratio = ep.score.asse / bcd.asse
        ratio_exact = ep.score.asse_exact / bcd.asse_exact
        viol = ", ".join(f"{k} {v:.3g}" for k, v in ep.score.violations.items()) or "none"
        lines.append(f"| {name} | {ep.score.asse:.4f} | {100 * ratio:.1f} | {ep.score.asse_exact:.4f} | "
                     f"{100 * ratio_exact:.1f} | {ep.score.feasible} | {viol} |")
        summary[name] = {"asse": ep.score.asse, "asse_exact": ep.score.asse_exact, "ratio_to_bcd": ratio,
                         "ratio_to_bcd_exact": ratio_exact, "feasible": ep.score.feasible,
                         "violations": ep.score.violations, "return": ep.episode_return}
    text = "\n".join(lines) + "\n"
    atomic_write_text(run_dir / "report.md", text)
    atomic_write_text(run_dir / "summary.json", json.dumps({"args": dataclasses.asdict(args), "train_s": train_s,
                                                            "policies": summary}, indent=2) + "\n")
    return text


def _interrupt(signum, frame) -> None:
    """SIGTERM ends training like Ctrl-C does: the model is saved before exiting."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    warnings.filterwarnings("ignore", message="rich is experimental")  # SB3's progress bar uses tqdm.rich
    torch.set_num_threads(args.torch_threads)
    scenario = load_scenario(args.scenario)
    run_dir = Path(args.out or f"runs/{args.algo}-seed{args.seed}")
    run_dir.mkdir(parents=True, exist_ok=True)
    settings = {**dataclasses.asdict(args), "config": dataclasses.asdict(config_for(args.algo))}
    print("solving BCD for the benchmark (cached after the first time) ...", flush=True)
    bcd = solve(scenario)
    print(f"BCD ASSE {bcd.asse:.4f} bps/Hz; training {args.algo.upper()} for {args.total_timesteps:,} steps "
          f"-> {run_dir}", flush=True)
    model, _ = build_model(args, scenario, run_dir)
    evaluator = BCDEvalCallback(scenario, bcd.asse, args.eval_freq, run_dir, settings)
    checkpoints = CheckpointEvery(run_dir / "checkpoints" / "latest", args.checkpoint_freq, scenario, settings)
    signal.signal(signal.SIGTERM, _interrupt)
    remaining = max(args.total_timesteps - int(model.num_timesteps), 0)
    start = time.perf_counter()
    interrupted = False
    try:
        model.learn(total_timesteps=remaining, callback=CallbackList([evaluator, checkpoints]), progress_bar=True,
                    reset_num_timesteps=not args.resume, tb_log_name=args.algo)
    except KeyboardInterrupt:
        interrupted = True
        print("\ninterrupted: saving the model before exiting", file=sys.stderr)
    train_s = time.perf_counter() - start
    save_checkpoint(model, run_dir / "checkpoints" / "latest", scenario, settings)
    env = model.get_env()
    save_agent(run_dir / "final", model, env if isinstance(env, VecNormalize) else None, scenario,
               {**settings, "num_timesteps": int(model.num_timesteps)})
    if interrupted:
        print(f"saved {run_dir / 'checkpoints' / 'latest'} at {model.num_timesteps:,} steps; continue with "
              f"`python train.py --resume {run_dir / 'checkpoints' / 'latest'} --out {run_dir}`")
        return 130
    evaluator.evaluate()  # a last point on the learning curve (and best/ if it is the best)
    agents = {"final": TrainedAgent.load(run_dir / "final"), "best": TrainedAgent.load(run_dir / "best")}
    print(report(run_dir, scenario, bcd, agents, args, train_s))
    print(f"wrote {run_dir / 'report.md'}; {model.num_timesteps:,} steps in {train_s / 60:.1f} min "
          f"({model.num_timesteps / max(train_s, 1e-9):,.0f} steps/s)")
    return 0


if __name__ == "__main__":
    run_cli(main)
