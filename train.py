"""Train a PPO or SAC agent on DualUAVSecure-v0 and grade it against the BCD benchmark policy.

    python train.py                      # PPO, paper scenario, default budget, report against BCD
    python train.py --algo sac --seed 1  # SAC
    python train.py --quick              # about a minute, for trying things out
    python train.py --randomize          # over the scenario distribution, selected on the val suite
    python train.py --randomize --enforce-budgets --gd-order x --residual-to tour --total-timesteps 6000000
                                         # models/ppo-general: the generalist (README)
    python train.py --resume runs/ppo-seed0/checkpoints/latest
    python train.py --seeds 0 1 2 3 4    # five runs one after the other and their aggregate (agents/seeds.py)

A run folder (``--out``, default ``runs/<algo>[-general][-quick]-seed<seed>``) receives: ``best/`` and ``final/``
(saved agents: model, normalisation, scenario, settings), ``checkpoints/latest`` (overwritten
every ``--checkpoint-freq`` steps and on Ctrl-C or SIGTERM, which end training at the next
environment step; a second one forces it), ``learning_curve.csv`` (deterministic ASSE against BCD
over training), TensorBoard logs in ``tb/``, and ``report.md`` / ``summary.json`` with the final
comparison against BCD. ``kill -USR1 PID`` prints every thread's stack to stderr, for a run that seems stuck.

With ``--randomize`` every environment draws a new scenario from ``ScenarioRandomizer()`` around the
paper's default at each reset (never one of the held-out ``test`` suite's); the periodic evaluation
grades the deterministic policy on every scenario of the ``val`` suite against its shipped BCD result,
``best/`` keeps the policy feasible on the most of them and, among those, with the best mean ratio
(0 for an infeasible plan), and the report is over the ``val`` suite. Grade it on the held-out suite
with ``python evaluate.py RUN/best bcd --suite test``.

With ``--seeds S [S ...]`` the same command trains each seed in ``OUT/<algo>[-general]-seedS`` (``--out``
names OUT, default ``runs/<algo>[-general]-seeds``; every other flag goes to each run), one after the
other or as Ray tasks with ``--ray [ADDRESS]``, and writes their aggregate, ``OUT/seeds.md`` /
``seeds.json`` (each seed, mean, min, max, IQM with a bootstrap 95 % interval) and
``OUT/learning_curves.png``; see :mod:`agents.seeds`.
"""

from __future__ import annotations

import argparse
import dataclasses
import faulthandler
import json
import signal
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path


def _interrupted_while_loading(signum, frame):
    """Ctrl-C while torch and SB3 load: one line and exit code 130, as run_cli does later, not a traceback."""
    sys.stderr.write("\ninterrupted\n")
    raise SystemExit(130)


if __name__ == "__main__":
    signal.signal(signal.SIGINT, _interrupted_while_loading)

import torch  # noqa: E402
from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback, CallbackList  # noqa: E402
from stable_baselines3.common.vec_env import VecNormalize  # noqa: E402

from agents.agent import (SCENARIO_FILE, VECNORMALIZE_FILE, AgentError, load_model,  # noqa: E402
                          load_vec_normalize, read_agent_folder, save_agent)
from agents.callbacks import BCDEvalCallback, SuiteEvalCallback  # noqa: E402
from agents.config import ALGORITHMS, config_for  # noqa: E402
from agents.factory import VECTORIZATIONS, make_vec_env  # noqa: E402
from agents.report import resolve_policy, summarize_policies, summary_table, write_report  # noqa: E402
from solvers import solve  # noqa: E402
from uav_secure_env import EnvConfig, Scenario, ScenarioRandomizer  # noqa: E402
from uav_secure_env.cli import ArgumentParser, load_scenario, run_cli  # noqa: E402
from uav_secure_env.config import GD_ORDERS, RESIDUAL_BASES  # noqa: E402
from uav_secure_env.suites import held_out_fingerprints, load_suite  # noqa: E402
from uav_secure_env.scenario import atomic_write_text  # noqa: E402

if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)  # loaded: Ctrl-C is a KeyboardInterrupt again


@dataclass
class Args:
    """Command-line arguments (each is a ``--flag``; underscores become dashes)."""

    algo: str = "ppo"
    """algorithm: ppo or sac"""
    total_timesteps: int | None = None
    """environment steps to train for, all environments together"""
    seed: int = 0
    """seed of the environments (seed + rank), the networks and the evaluation"""
    n_envs: int | None = None
    """parallel environments"""
    vec_env: str = "auto"
    """native (one batched DualUAVSecureVectorEnv), dummy (SB3's DummyVecEnv) or auto (native from 16 envs on);
    the same episodes to float rounding"""
    scenario: str | None = None
    """scenario JSON (default: the paper's Table III)"""
    out: str | None = None
    """run folder (default: runs/<algo>[-general][-quick]-seed<seed>)"""
    resume: str | None = None
    """agent or checkpoint folder to continue from (its step count carries on)"""
    quick: bool = False
    """a run of about a minute: 20,000 steps, frequent evaluation (explicit step flags still win)"""
    randomize: bool = False
    """train over the scenario distribution (a new ScenarioRandomizer() draw at every reset; graded and
    selected on the val suite); the default run folder is runs/<algo>-general-seed<seed>"""
    enforce_budgets: bool = False
    """hold the propulsion budgets and the interference limit by projection in the action mapping
    (EnvConfig.enforce_budgets; the agent is played so afterwards), not only by penalties"""
    gd_order: str = "scenario"
    """the order of the GDs in the observation and the scheduling scores: scenario (as numbered) or x (by
    ascending x, so a policy over many layouts does not depend on their numbering; EnvConfig.gd_order)"""
    residual_to: str = "none"
    """none, or tour: the action corrects the loitering-tour heuristic's action (residual policy learning;
    zeros replay the heuristic; EnvConfig.residual_to)"""
    eval_freq: int = 20_000
    """environment steps between deterministic evaluations against BCD"""
    checkpoint_freq: int = 50_000
    """environment steps between checkpoints"""
    torch_threads: int = 1
    """torch CPU threads (1 is fastest on a small shared machine)"""
    seeds: list[int] | None = None
    """train one run per seed (OUT/<algo>[-general]-seedS; --out names OUT, default runs/<algo>[-general]-seeds)
    with the other flags and aggregate them into OUT/seeds.md, seeds.json and learning_curves.png"""
    ray: str | None = None
    """with --seeds: train the seeds as Ray tasks of one CPU each, on a local Ray instance or the cluster at ADDRESS"""
    force: bool = False
    """with --seeds: retrain the seeds whose run folder already holds a finished summary.json (else read)"""


#: settings a resumed run takes from its checkpoint unless the flag is given (``scenario`` comes from its
#: scenario.json), so that ``--resume`` alone continues the same run to the same final step count
_INHERITED = ("algo", "total_timesteps", "seed", "n_envs", "vec_env", "out", "eval_freq", "checkpoint_freq",
              "torch_threads", "randomize", "enforce_budgets", "gd_order", "residual_to")


#: flags whose default depends on --algo: the attribute of the algorithm's configuration class
_PER_ALGO_DEFAULTS = {"total_timesteps": "default_timesteps", "n_envs": "default_n_envs"}


def _given_flags(argv: list[str] | None = None) -> dict:
    """The flags given on the command line, by ``Args`` field name (argparse's values, before any defaults)."""
    parser = ArgumentParser(prog="python train.py", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    docs = _field_docs()
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        if f.name == "seeds":
            parser.add_argument(flag, type=int, nargs="+", default=None, metavar="S", help=docs[f.name])
        elif f.name == "ray":  # as in python -m solvers suite: "" is a local Ray instance
            parser.add_argument(flag, nargs="?", const="", default=None, metavar="ADDRESS", help=docs[f.name])
        elif f.type in ("bool", bool):
            parser.add_argument(flag, action="store_true", default=None, help=docs[f.name])  # None: not given
        else:
            kind = int if f.type in ("int", int, "int | None") else str
            suffix = "" if f.default is None else f" (default: {f.default})"
            if f.name in _PER_ALGO_DEFAULTS:  # from the configurations, per algorithm
                attr = _PER_ALGO_DEFAULTS[f.name]
                suffix = " (default: " + ", ".join(f"{getattr(cls, attr):,} for {name.upper()}"
                                                   for name, cls in ALGORITHMS.items()) + ")"
            # None marks "not given": the default (or, with --resume, the checkpoint's value) is filled in below
            parser.add_argument(flag, type=kind, default=None, help=docs[f.name] + suffix)
    return {k: v for k, v in vars(parser.parse_args(argv)).items() if v is not None}


def parse_args(argv: list[str] | None = None) -> Args:
    given = _given_flags(argv)
    for name in ("scenario", "out", "resume"):  # an unset shell variable is an error, never "not given"
        if isinstance(given.get(name), str) and not given[name].strip():
            raise ValueError(f"--{name}: must be a path, got an empty string")
    _check_seeds(given)
    values = {f.name: f.default for f in dataclasses.fields(Args)}
    if given.get("resume"):
        src, previous = _resume_source(given["resume"])
        values.update({k: previous[k] for k in _INHERITED if previous.get(k) is not None})
        values["scenario"] = str(src / SCENARIO_FILE)
    values.update(given)
    args = Args(**values)
    if args.algo not in ("ppo", "sac"):
        raise ValueError(f"--algo: must be ppo or sac, got {args.algo!r}")
    if args.gd_order not in GD_ORDERS:
        raise ValueError(f"--gd-order: must be one of {', '.join(GD_ORDERS)}, got {args.gd_order!r}")
    if args.residual_to not in RESIDUAL_BASES:
        raise ValueError(f"--residual-to: must be one of {', '.join(RESIDUAL_BASES)}, got {args.residual_to!r}")
    if args.vec_env not in VECTORIZATIONS:
        raise ValueError(f"--vec-env: must be one of {', '.join(VECTORIZATIONS)}, got {args.vec_env!r}")
    cfg = config_for(args.algo)
    args.total_timesteps = cfg.default_timesteps if args.total_timesteps is None else args.total_timesteps
    args.n_envs = cfg.default_n_envs if args.n_envs is None else args.n_envs
    for name in ("total_timesteps", "n_envs", "eval_freq", "checkpoint_freq", "torch_threads", "seed"):
        value, low = getattr(args, name), 0 if name == "seed" else 1
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"--{name.replace('_', '-')}: must be an integer >= {low}, got {value!r}")
    for name in ("scenario", "out"):
        if getattr(args, name) is not None and not isinstance(getattr(args, name), str):
            raise ValueError(f"--{name}: must be a path, got {getattr(args, name)!r}")
    if args.quick:  # flags given explicitly win over the quick mode's values
        for name, value in (("total_timesteps", 20_000), ("eval_freq", 5_000), ("checkpoint_freq", 10_000)):
            if name not in given:
                setattr(args, name, value)
    return args


def _check_seeds(given: dict) -> None:
    """--seeds: distinct integers >= 0, not with --seed or --resume; --ray and --force only with it."""
    seeds = given.get("seeds")
    if seeds is None:
        for name in ("ray", "force"):
            if name in given:
                raise ValueError(f"--{name}: only with --seeds (several runs)")
        return
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds: must be distinct integers >= 0, got {' '.join(map(str, seeds))}")
    for name in ("seed", "resume"):
        if name in given:
            raise ValueError(f"--seeds: not with --{name} (each seed is a fresh run; resume one run by its folder)")


def _resume_source(path: str) -> tuple[Path, dict]:
    """The folder to resume from and its settings; a missing or damaged checkpoint is a one-line error."""
    try:
        src, settings, _, _ = read_agent_folder(path)
    except AgentError as exc:
        raise ValueError(f"--resume {path}: no model.zip there, or a damaged checkpoint (point it at a "
                         f"checkpoint or agent folder): {exc}") from None
    return src, settings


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
    """Save the agent to ``folder`` every ``freq`` steps (overwriting: the latest is what resume needs).

    Checkpoints are taken at the start of a rollout, after the update that used the previous one, so
    the saved step count is one the algorithm itself stops at (a multiple of the rollout size for
    PPO) and a resumed run ends at the same step count as an uninterrupted one. ``aligned`` is the
    step count of the last such point: the number of steps the saved weights have learnt from.
    """

    def __init__(self, folder: Path, freq: int, scenario, settings: dict):
        super().__init__()
        self.folder, self.freq, self.scenario, self.settings = folder, freq, scenario, settings
        self._last = 0
        self.aligned: int | None = None  # None until training starts

    def _on_training_start(self) -> None:
        self._last = self.aligned = int(self.model.num_timesteps)

    def _on_rollout_start(self) -> None:
        self.aligned = int(self.model.num_timesteps)
        if self.aligned - self._last >= self.freq:
            self._last = self.aligned
            save_checkpoint(self.model, self.folder, self.scenario, self.settings)

    def _on_step(self) -> bool:
        return True


def save_checkpoint(model, folder: Path, scenario, settings: dict) -> None:
    env = model.get_env()
    save_agent(folder, model, env if isinstance(env, VecNormalize) else None, scenario,
               {**settings, "num_timesteps": int(model.num_timesteps)})


def build_model(args: Args, scenario, run_dir: Path, randomizer: ScenarioRandomizer | None = None,
                env_config: EnvConfig | None = None):
    cfg = config_for(args.algo)
    if args.resume:
        src, settings, saved_scenario, _ = read_agent_folder(args.resume)
        if settings["algo"] != args.algo:
            raise ValueError(f"--resume {args.resume}: a {settings['algo'].upper()} checkpoint; resume it with "
                             f"--algo {settings['algo']} (or leave --algo out)")
        if saved_scenario.n_gds != scenario.n_gds:
            raise ValueError(f"--resume {args.resume}: trained for K = {saved_scenario.n_gds} GDs, but the scenario "
                             f"has K = {scenario.n_gds}; its networks only fit scenarios with K = "
                             f"{saved_scenario.n_gds}")
        venv = make_vec_env(scenario, args.n_envs, args.seed, gamma=cfg.gamma, vectorization=args.vec_env,
                            randomizer=randomizer, config=env_config)
        if (src / VECNORMALIZE_FILE).is_file():
            venv = load_vec_normalize(src, venv.venv)
        residual = env_config is not None and env_config.residual_to != "none"  # a longer observation
        model = load_model(src, args.algo, scenario, residual, env=venv, tensorboard_log=str(run_dir / "tb"))
        return model, cfg
    venv = make_vec_env(scenario, args.n_envs, args.seed, gamma=cfg.gamma, vectorization=args.vec_env,
                        randomizer=randomizer, config=env_config)
    algo_cls = PPO if args.algo == "ppo" else SAC
    model = algo_cls("MlpPolicy", venv, seed=args.seed, device="cpu", tensorboard_log=str(run_dir / "tb"),
                     verbose=0, **cfg.sb3_kwargs(args.n_envs))
    return model, cfg


def report(run_dir: Path, scenarios: dict[str, Scenario], args: Args, train_s: float, suite: str | None = None) -> str:
    """best/ and final/ against BCD through evaluate.py's report writer (:func:`agents.report.write_report`: the same
    grading rules, tables and figures) into ``run_dir/eval``; ``report.md`` gets the training's header and the
    summary, ``summary.json`` the per-policy figures that ``--seeds`` aggregates."""
    specs = [dataclasses.replace(resolve_policy(str(run_dir / name)), name=name) for name in ("best", "final")]
    metrics = write_report(run_dir / "eval", scenarios, specs + [resolve_policy("bcd")], seed=0,
                           figures=len(scenarios) <= 8)
    overall = summarize_policies(metrics)
    hint = ""
    if suite is None:
        graded = f"on {args.scenario or 'the paper default scenario'}"
        ((tag, data),) = metrics.items()
        policies = {name: {"asse": m["asse"], "asse_exact": m["asse_exact"], "ratio_to_bcd": m["ratio_to_bcd"],
                           "ratio_to_bcd_exact": m["ratio_to_bcd_exact"], "feasible": m["feasible"],
                           "violations": {v["constraint"]: v["excess"] for v in m["violations"]}, "return": m["return"]}
                    for name, m in data["policies"].items()}
    else:
        graded = f"over the scenario distribution, graded on suite {suite} ({len(scenarios)} scenarios)"
        hint = f" Grade it on the held-out suite with `python evaluate.py {run_dir / 'best'} bcd --suite test`."
        policies = {name: {"feasible": overall[name]["feasible"], "scenarios": len(scenarios),
                           "score": overall[name]["score"], "mean_ratio_feasible": overall[name]["mean_ratio"],
                           "ratios": {tag: data["policies"][name]["ratio_to_bcd"] for tag, data in metrics.items()},
                           "feasible_by_scenario": {tag: data["policies"][name]["feasible"]
                                                    for tag, data in metrics.items()}}
                    for name in ("best", "final")}
    text = "\n".join([f"# {args.algo.upper()} against BCD", "",
                      f"Trained {graded}; seed {args.seed}; {_duration(train_s)} of training.{hint} The full report "
                      f"(per scenario, figures, plans) is {run_dir / 'eval' / 'report.md'}.", "",
                      summary_table(overall)]) + "\n"
    atomic_write_text(run_dir / "report.md", text)
    atomic_write_text(run_dir / "summary.json", json.dumps({"args": dataclasses.asdict(args), "train_s": train_s,
                                                            **({"suite": suite} if suite else {}),
                                                            "policies": policies}, indent=2) + "\n")
    return text


def _duration(seconds: float) -> str:
    """``"42 s"`` below a minute, else ``"4.0 min"``."""
    return f"{seconds:.0f} s" if seconds < 60 else f"{seconds / 60:.1f} min"


_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_received: list[int] = []


def _interrupt(signum, frame) -> None:
    """SIGINT (Ctrl-C) and SIGTERM end training the same way: the model is saved before exiting.

    The first signal is only recorded, and :class:`_StopOnSignal` ends ``learn`` at the next environment
    step: an exception raised at an arbitrary point could leave a lock of the progress bar, the TensorBoard
    writer or torch held, and the process hanging at exit after its save. A second signal forces the stop.
    """
    _received.append(signum)
    if len(_received) > 1:
        raise KeyboardInterrupt


class _StopOnSignal(BaseCallback):
    """Ends ``learn`` (SB3 then closes the progress bar) at the first step after a signal arrived."""

    def _on_step(self) -> bool:
        return not _received


class _SignalsDeferred:
    """Ignore SIGINT and SIGTERM while the final folders are written, so a second Ctrl-C cannot cut a save."""

    def __enter__(self):
        self._old = {s: signal.signal(s, signal.SIG_IGN) for s in _SIGNALS}

    def __exit__(self, *exc):
        for s, handler in self._old.items():
            signal.signal(s, handler)


def _register_stack_dump() -> None:
    """``kill -USR1 PID`` prints every thread's stack to the process's stderr (POSIX; a diagnostic only)."""
    if hasattr(signal, "SIGUSR1") and sys.__stderr__ is not None:
        faulthandler.register(signal.SIGUSR1, file=sys.__stderr__, all_threads=True)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.seeds is not None:  # one run per seed, then their aggregate
        from agents.seeds import default_out, train_flags, train_seeds

        out = Path(args.out or default_out(args.algo, args.randomize))
        defaults = {f.name: f.default for f in dataclasses.fields(Args)}
        return train_seeds(args.seeds, train_flags(_given_flags(argv)), out, dataclasses.asdict(args), defaults,
                           force=args.force, use_ray=args.ray is not None, ray_address=args.ray or None)
    warnings.filterwarnings("ignore", message="rich is experimental")  # SB3's progress bar uses tqdm.rich
    torch.set_num_threads(args.torch_threads)
    _register_stack_dump()
    scenario = load_scenario(args.scenario)
    if args.randomize and scenario != Scenario.paper_default():
        raise ValueError("--randomize: trains over ScenarioRandomizer() around the paper's default scenario; "
                         "leave --scenario out")
    kind = ("general-" if args.randomize else "") + ("quick-" if args.quick else "")  # never over a full run's
    run_dir = Path(args.out or f"runs/{args.algo}-{kind}seed{args.seed}")
    run_dir.mkdir(parents=True, exist_ok=True)
    env_config = EnvConfig(enforce_budgets=args.enforce_budgets, gd_order=args.gd_order, residual_to=args.residual_to)
    settings = {**dataclasses.asdict(args), "config": dataclasses.asdict(config_for(args.algo)),
                "env_config": dataclasses.asdict(env_config)}
    randomizer, suite, bcd_val = None, None, {}
    if args.randomize:
        randomizer = ScenarioRandomizer(exclude=held_out_fingerprints())  # never a test-suite scenario
        suite = load_suite("val")
        bcd_val = {sid: solve(s).asse for sid, s in suite.scenarios.items()}  # shipped with the suite
        print(f"training {args.algo.upper()} over the scenario distribution for {args.total_timesteps:,} steps, "
              f"graded on suite val ({len(bcd_val)} scenarios, BCD mean ASSE "
              f"{sum(bcd_val.values()) / len(bcd_val):.4f} bps/Hz) -> {run_dir}", flush=True)
        evaluator = SuiteEvalCallback(scenario, suite.scenarios, bcd_val, args.eval_freq, run_dir, settings,
                                      restore_best=bool(args.resume))
    else:
        print("solving BCD for the benchmark (cached after the first time) ...", flush=True)
        bcd = solve(scenario)
        print(f"BCD ASSE {bcd.asse:.4f} bps/Hz; training {args.algo.upper()} for {args.total_timesteps:,} steps "
              f"-> {run_dir}", flush=True)
        evaluator = BCDEvalCallback(scenario, bcd.asse, args.eval_freq, run_dir, settings,
                                    restore_best=bool(args.resume))
    model, _ = build_model(args, scenario, run_dir, randomizer, env_config)
    checkpoints = CheckpointEvery(run_dir / "checkpoints" / "latest", args.checkpoint_freq, scenario, settings)
    first_step = int(model.num_timesteps)  # > 0 for a resumed run
    remaining = max(args.total_timesteps - first_step, 0)
    start = time.perf_counter()
    _received.clear()
    previous = {s: signal.signal(s, _interrupt) for s in _SIGNALS}
    try:
        model.learn(total_timesteps=remaining, callback=CallbackList([evaluator, checkpoints, _StopOnSignal()]),
                    progress_bar=True, reset_num_timesteps=not args.resume, tb_log_name=args.algo)
    except KeyboardInterrupt:  # a second signal
        pass
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    interrupted = bool(_received)
    if interrupted:
        # the steps of an unfinished rollout were never learnt from: count up to the last update only
        if checkpoints.aligned is not None:
            model.num_timesteps = checkpoints.aligned
        print("\ninterrupted: saving the model before exiting", file=sys.stderr)
    train_s = time.perf_counter() - start
    with _SignalsDeferred():
        save_checkpoint(model, run_dir / "checkpoints" / "latest", scenario, settings)
        env = model.get_env()
        save_agent(run_dir / "final", model, env if isinstance(env, VecNormalize) else None, scenario,
                   {**settings, "num_timesteps": int(model.num_timesteps)})
    if interrupted:
        print(f"saved {run_dir / 'checkpoints' / 'latest'} at {model.num_timesteps:,} steps; continue with "
              f"`python train.py --resume {run_dir / 'checkpoints' / 'latest'}`", flush=True)
        return 128 + (_received[-1] if _received else signal.SIGINT)
    evaluator.evaluate()  # a last point on the learning curve (and best/ if it is the best)
    if suite is not None:
        print(report(run_dir, suite.scenarios, args, train_s, suite.name))
    else:
        print(report(run_dir, {Path(args.scenario).stem if args.scenario else "paper": scenario}, args, train_s))
    done = int(model.num_timesteps) - first_step  # this run's steps, not those of the run it resumed
    earlier = f" (of {int(model.num_timesteps):,} in all)" if first_step else ""
    print(f"wrote {run_dir / 'report.md'}; {done:,} steps{earlier} in {_duration(train_s)}"
          + (f" ({done / train_s:,.0f} steps/s)" if done and train_s > 0 else ""))
    return 0


if __name__ == "__main__":
    run_cli(main)
