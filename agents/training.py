"""Training a PPO or SAC agent on DualUAVSecure-v0 and grading it against BCD: what ``python train.py`` runs.

    from agents.training import Args, train

    result = train(Args(quick=True, out="runs/try"))   # the run folder, as `python train.py --quick --out runs/try`
    result.out / "best"                                 # an agent folder (agents.TrainedAgent.load)

:class:`Args` holds every setting (``train.py``'s flags are its fields, ``--ppo.*``, ``--sac.*`` and ``--env.*`` its
sections); :func:`train` resolves them (:func:`resolve`), trains, saves ``best/``, ``final/`` and
``checkpoints/latest``, grades against BCD and writes ``report.md`` / ``summary.json`` in the run folder (see
``train.py``'s docstring for the folder), and returns a :class:`TrainResult`. ``Args(seeds=[0, 1, 2])`` trains
several seeds and aggregates them (:mod:`agents.seeds`); ``Args(randomize=True)`` trains over the scenario
distribution (:func:`scenarios_of`: around ``base_scenario``, graded on ``val_suite``, ``test_suite`` held out).
:func:`args_from_config` reads a ``--config`` file. A user mistake is a ValueError naming the flag (one line under
:func:`uav_secure_env.cli.run_cli`); Ctrl-C or SIGTERM ends training at the next step with the model saved.
"""

from __future__ import annotations

import dataclasses
import faulthandler
import json
import os
import shutil
import signal
import sys
import time
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ProgressBarCallback
from stable_baselines3.common.vec_env import VecNormalize

from solvers import solve
from uav_secure_env import EnvConfig, Scenario, ScenarioRandomizer
from uav_secure_env.cli import load_scenario
from uav_secure_env.outputs import OutputError, claim_folder, folder_kind
from uav_secure_env.provenance import usable_cores
from uav_secure_env.randomizer import fingerprint
from uav_secure_env.scenario import ScenarioError, atomic_write_text
from uav_secure_env.suites import Suite, load_suite

from .agent import (K_MAX_KEY, NORMALIZED_KEY, SCENARIO_FILE, VECNORMALIZE_FILE, AgentError, TrainedAgent,
                    load_model, load_vec_normalize, read_agent_folder, save_agent)
from .callbacks import BCDEvalCallback, SuiteEvalCallback
from .config import PPOConfig, SACConfig, config_for
from .config_file import read_config_file
from .evaluation import bcd_references, grade_on_suite, left_out_line
from .factory import make_vec_env
from .report import resolve_policy, summarize_policies, summary_table, write_report

__all__ = ["Args", "TrainResult", "Distribution", "train", "resolve", "args_from_config", "scenarios_of",
           "run_settings", "summary_args", "prepare_run_folder", "build_model", "CheckpointEvery", "save_checkpoint",
           "report", "steps_trained", "WholeRolloutsProgressBar", "register_stack_dump", "MAX_N_ENVS"]


#: ``--jax-bank-jobs``' default spreads a bank of at least this many scenarios over the cores.
BANK_JOBS_FROM = 256


@dataclass
class Args:
    """Train a PPO or SAC agent on DualUAVSecure-v0 and grade it against BCD (see the module docstring)."""

    algo: Literal["ppo", "sac"] = "ppo"
    """algorithm; its settings are the --ppo.* or --sac.* flags"""
    backend: Literal["sb3", "jax"] = "sb3"
    """sb3 (Stable-Baselines3, torch) or jax (PPO compiled with the JAX environment, agents/jax_ppo.py; the jax extra;
    --seeds train in one process; the same folders, grading and report)"""
    jax_bank: int = 4096
    """with --backend jax --randomize: scenarios drawn once from the randomizer (seeded by --seed), which resets draw
    from inside the compiled training"""
    jax_bank_jobs: int | None = None
    """processes that build the bank's rows (a residual base's plan each; the same rows whatever the count); None:
    one per usable core for a bank of at least 256 scenarios (each spawned process costs a few seconds to start), else
    this one"""
    total_timesteps: int | None = None
    """environment steps to train for, all environments together (None: 2,000,000 for PPO, 300,000 for SAC)"""
    seed: int = 0
    """seed of the environments (seed + rank), the networks and the evaluation"""
    n_envs: int | None = None
    """parallel environments (None: 64 for PPO, 4 for SAC)"""
    vec_env: Literal["auto", "native", "dummy"] = "auto"
    """native (one batched DualUAVSecureVectorEnv), dummy (SB3's DummyVecEnv) or auto (native from 16 envs)"""
    scenario: str | None = None
    """scenario JSON (None: the paper's Table III)"""
    out: str | None = None
    """run folder (None: runs/<algo>[-general][-quick]-seed<seed>)"""
    resume: str | None = None
    """agent or checkpoint folder to continue (its steps, settings and hyperparameters; other flags given win)"""
    config: str | None = None
    """JSON or YAML file of settings (the flags' names nested by section, ppo.learning_rate as ppo then
    learning_rate) or a run's settings.json"""
    quick: bool = False
    """about a minute: 20,000 steps, evaluation every 5,000, checkpoints every 10,000 (flags given win)"""
    randomize: bool = False
    """train over the scenario distribution (a draw around --base-scenario per reset), selected on --val-suite"""
    wide: bool = False
    """with --randomize: the wide distribution (ScenarioRandomizer.wide(): K from 2 to 8, Gamma, the budgets, T, the
    powers, R_min, r_E), every scenario padded to 8 GDs; needs --backend jax; sets --ppo.gd-set and
    --env.observe-scenario, and the suites val-wide and test-wide, unless given"""
    base_scenario: str | None = None
    """with --randomize: scenario JSON the randomizer draws around, keeping its K, endpoints, budgets (None: paper's)"""
    val_suite: str = "val"
    """with --randomize: suite graded during training, selecting best/ (a shipped suite's name or a folder of JSONs)"""
    test_suite: str = "test"
    """with --randomize: held-out suite (name or folder), never drawn in training; the report grades best/ on it"""
    eval_freq: int = 20_000
    """environment steps between deterministic evaluations against BCD"""
    checkpoint_freq: int = 50_000
    """environment steps between checkpoints"""
    torch_threads: int = 1
    """torch CPU threads (1 is fastest on a small shared machine)"""
    seeds: list[int] | None = None
    """one run per seed in OUT/<algo>[-general]-seedS (--out: OUT), aggregated in OUT/seeds.md, seeds.json"""
    ray: str | None = None
    """with --seeds: the seeds as Ray tasks of one CPU, on the cluster at ADDRESS (a bare --ray: a local one)"""
    force: bool = False
    """replace the run that --out already holds (else an error); with --seeds: retrain the seeds whose run folder
    holds a finished run (else read)"""
    ppo: PPOConfig = PPOConfig()
    """PPO's hyperparameters (agents.config.PPOConfig)"""
    sac: SACConfig = SACConfig()
    """SAC's hyperparameters (agents.config.SACConfig)"""
    env: EnvConfig = EnvConfig()
    """the environment's settings (uav_secure_env.EnvConfig): penalty weights, projections, observation"""

    def algo_config(self) -> PPOConfig | SACConfig:
        """The configuration of the chosen algorithm (``ppo`` or ``sac``)."""
        return self.ppo if self.algo == "ppo" else self.sac


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` did: ``out``, the run folder (with ``seeds``, the folder of the seeds' runs and their
    aggregate), and ``code``, the command's exit status: 0 finished, 128 + the signal's number for a run interrupted
    (its checkpoint saved; resume it), 1 when a seed failed."""

    out: Path
    code: int


@dataclass(frozen=True)
class Distribution:
    """What a run with ``randomize`` trains over: draws of ``randomizer`` around ``base`` (never a scenario of
    ``test``: the randomizer excludes its fingerprints), graded during training on ``val`` (which selects
    ``best/``) and, held out, on ``test`` in the final report."""

    base: Scenario
    randomizer: ScenarioRandomizer
    val: Suite
    test: Suite


#: Most environments a run steps at once (PPO's default is 64; the native vector environment bounds its own tables).
MAX_N_ENVS = 65_536
#: the nested configurations of Args, each a frozen dataclass
_SECTIONS = ("ppo", "sac", "env")

#: settings a resumed run takes from its checkpoint unless the flag is given (``scenario`` comes from its
#: scenario.json, the algorithm's and the environment's configurations from its settings), so that ``--resume``
#: alone continues the same run to the same final step count
_INHERITED = ("algo", "backend", "jax_bank", "total_timesteps", "seed", "n_envs", "vec_env", "out", "eval_freq",
              "checkpoint_freq", "torch_threads", "randomize", "wide", "val_suite", "test_suite")

#: keys of a run's settings.json that record the run rather than set it: a --config file ignores them
_RECORDED_ONLY = ("out", "resume", "num_timesteps", "best_eval", NORMALIZED_KEY, "config_file", "seeds", "ray",
                  "force", "enforce_budgets", "gd_order", "residual_to", K_MAX_KEY)

#: the settings that only a run over the distribution takes, with their defaults
_RANDOMIZE_ONLY = {"base_scenario": None, "val_suite": "val", "test_suite": "test", "wide": False}
#: the wide distribution's suites (--wide), in place of val and test unless given
_WIDE_SUITES = {"val_suite": "val-wide", "test_suite": "test-wide"}


# --------------------------------------------------------------------------- settings


def args_from_config(path: str, base: Args | None = None) -> tuple[Args, set[str]]:
    """``base`` (default ``Args()``) with the settings of a ``--config`` file (:mod:`agents.config_file`: JSON or
    YAML, or a run's settings.json) and the field paths the file sets."""
    values = read_config_file(path, Args, _SECTIONS, _RECORDED_ONLY)
    try:
        return _with_values(base or Args(), values), _paths(values)
    except ValueError as exc:  # a section's range (ppo.gamma, env.it_penalty, ...): named with the file
        raise ValueError(f"--config {path}: {exc}") from None


def _with_values(base: Args, values: dict) -> Args:
    """``base`` with ``values`` (``{field: value, section: {field: value}}``), each section validated."""
    changes = {k: v for k, v in values.items() if k not in _SECTIONS}
    for section in _SECTIONS:
        if values.get(section):  # (each configuration's __post_init__ validates and turns net_arch into a tuple)
            changes[section] = dataclasses.replace(getattr(base, section), **values[section])
    return dataclasses.replace(base, **changes)


def _paths(values: dict) -> set[str]:
    """The field paths set by ``values`` (``{field: value, section: {field: value}}``)."""
    out = {k for k in values if k not in _SECTIONS}
    for section in _SECTIONS:
        out |= {f"{section}.{k}" for k in values.get(section, {})}
    return out


def _differing(args: Args) -> set[str]:
    """The field paths where ``args`` differs from ``Args()``: what a caller of :func:`train` counts as given."""
    defaults = Args()
    given = {f.name for f in dataclasses.fields(Args)
             if f.name not in _SECTIONS and getattr(args, f.name) != getattr(defaults, f.name)}
    for section in _SECTIONS:
        mine, default = getattr(args, section), getattr(defaults, section)
        given |= {f"{section}.{f.name}" for f in dataclasses.fields(mine)
                  if getattr(mine, f.name) != getattr(default, f.name)}
    return given


def resolve(args: Args, given: Iterable[str] | None = None) -> Args:
    """The settings a run trains with: a checked, completed copy of ``args``.

    ``given`` are the field paths set on purpose (``train.py`` passes those of its command line and ``--config``
    file); None counts those that differ from ``Args()``'s. A resumed run takes from its checkpoint the settings of
    ``_INHERITED`` not given, its hyperparameters and its scenario; ``quick`` sets the budget and frequencies not
    given; a budget or environment count of None becomes the algorithm's default. A mistake is a ValueError naming
    the flag. Resolving resolved settings changes nothing."""
    given = _differing(args) if given is None else set(given)
    args = dataclasses.replace(args)
    for name in ("scenario", "out", "resume", "base_scenario"):  # an unset shell variable: an error, never "not given"
        if isinstance(getattr(args, name), str) and not getattr(args, name).strip():
            raise ValueError(f"--{name.replace('_', '-')}: must be a path, got an empty string")
    for name in ("val_suite", "test_suite"):
        if not isinstance(getattr(args, name), str) or not getattr(args, name).strip():
            raise ValueError(f"--{name.replace('_', '-')}: must be a suite's name or a folder, got "
                             f"{getattr(args, name)!r}")
    _check_seeds(args, given)
    for section in ("ppo", "sac"):
        if section != args.algo and any(p.startswith(section + ".") for p in given):
            raise ValueError(f"--{section}.*: settings of {section.upper()}, but --algo is {args.algo}")
    if args.resume:
        if any(p.startswith(("ppo.", "sac.")) for p in given):
            raise ValueError("--resume: a resumed run keeps its checkpoint's hyperparameters; --ppo.* and --sac.* "
                             "cannot change them")
        src, previous = _resume_source(args.resume)
        inherited = {k: previous[k] for k in _INHERITED if previous.get(k) is not None and k not in given}
        algo = inherited.get("algo", args.algo)
        if isinstance(previous.get("config"), dict):
            inherited[algo] = previous["config"]
        if isinstance(previous.get("env_config"), dict):
            inherited["env"] = {k: v for k, v in previous["env_config"].items() if f"env.{k}" not in given}
        args = _with_values(args, inherited)
        if args.randomize:  # the checkpoint's scenario.json is the randomizer's base it was trained around
            args.base_scenario, args.scenario = str(src / SCENARIO_FILE), None
        else:  # (a run over the distribution resumed with --no-randomize: on its base alone, without its suites)
            args.scenario = str(src / SCENARIO_FILE)
            for name in ("val_suite", "test_suite"):
                if name not in given:
                    setattr(args, name, _RANDOMIZE_ONLY[name])
    if not args.randomize:
        for name, default in _RANDOMIZE_ONLY.items():
            if getattr(args, name) != default:
                raise ValueError(f"--{name.replace('_', '-')}: only with --randomize (a run over the scenario "
                                 "distribution); --scenario names the one scenario a run trains on")
    if args.wide:
        if args.backend != "jax":
            raise ValueError(f"--wide: trains with --backend jax only (its scenarios differ in K and in every number "
                             f"the SB3 vector environment shares), got --backend {args.backend}")
        for flag, section, name in (("--ppo.gd-set", "ppo", "gd_set"), ("--env.observe-scenario", "env",
                                                                       "observe_scenario")):
            if f"{section}.{name}" in given and not getattr(getattr(args, section), name):
                raise ValueError(f"--wide: needs {flag} (a policy for every K sees the GDs as a set and the scenario's "
                                 f"numbers); leave --no-{flag[2:]} out")
            setattr(args, section, dataclasses.replace(getattr(args, section), **{name: True}))
        for name, suite in _WIDE_SUITES.items():
            if name not in given and getattr(args, name) == _RANDOMIZE_ONLY[name]:
                setattr(args, name, suite)
    if args.total_timesteps is None:
        args.total_timesteps = config_for(args.algo).default_timesteps
    if args.n_envs is None:
        args.n_envs = config_for(args.algo).default_n_envs
    if args.backend == "jax" and args.algo != "ppo":
        raise ValueError(f"--backend jax: trains PPO only (--algo ppo), got --algo {args.algo}")
    if args.jax_bank_jobs is not None and (isinstance(args.jax_bank_jobs, bool) or not isinstance(
            args.jax_bank_jobs, int) or args.jax_bank_jobs < 1):
        raise ValueError(f"--jax-bank-jobs: must be an integer >= 1 (or left out: one per core), got "
                         f"{args.jax_bank_jobs!r}")
    for name in ("total_timesteps", "n_envs", "eval_freq", "checkpoint_freq", "torch_threads", "seed", "jax_bank"):
        value, low = getattr(args, name), 0 if name == "seed" else 1
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"--{name.replace('_', '-')}: must be an integer >= {low}, got {value!r}")
    if args.n_envs > MAX_N_ENVS:
        raise ValueError(f"--n-envs: at most {MAX_N_ENVS:,} environments, got {args.n_envs:,}")
    if args.torch_threads > (os.cpu_count() or 1):
        raise ValueError(f"--torch-threads: at most the {os.cpu_count() or 1} CPUs of this machine, got "
                         f"{args.torch_threads}")
    if args.quick:  # flags given explicitly win over the quick mode's values
        for name, value in (("total_timesteps", 20_000), ("eval_freq", 5_000), ("checkpoint_freq", 10_000)):
            if name not in given:
                setattr(args, name, value)
    return args


def _check_seeds(args: Args, given: set[str]) -> None:
    """--seeds: distinct integers >= 0, not with --seed or --resume; --ray only with it. (A --config file's seed is
    not counted as given with --seeds, which replaces it; its resume never is: a file does not set it.)"""
    if args.seeds is None:
        if "ray" in given:
            raise ValueError("--ray: only with --seeds (several runs)")
        return
    seeds = args.seeds
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds: must be distinct integers >= 0, got {' '.join(map(str, seeds)) or 'none'}")
    for name in ("seed", "resume"):
        if name in given:
            raise ValueError(f"--seeds: not with --{name} (each seed is a fresh run; resume one run by its folder)")


def summary_args(args: Args) -> dict:
    """``args`` as JSON data (tuples as lists), as summary.json records them and ``--seeds`` compares them."""
    return json.loads(json.dumps(dataclasses.asdict(args)))


def run_settings(args: Args) -> dict:
    """A run's settings.json: every setting, the algorithm's configuration as ``config`` and the environment's as
    ``env_config`` (the keys agent folders are read by), the ``--config`` file as ``config_file``."""
    top = {f.name: getattr(args, f.name) for f in dataclasses.fields(Args) if f.name not in (*_SECTIONS, "config")}
    return {**top, "config_file": args.config, "config": dataclasses.asdict(args.algo_config()),
            "env_config": dataclasses.asdict(args.env), **({K_MAX_KEY: wide_k_max()} if args.wide else {})}


def wide_k_max() -> int:
    """The GDs a policy over the wide distribution is padded to: its largest K."""
    return ScenarioRandomizer.wide().n_gds_range[1]


# --------------------------------------------------------------------------- the scenarios


def scenarios_of(args: Args) -> tuple[Scenario, Distribution | None]:
    """The scenario a run trains on and, with ``randomize``, the distribution (the scenario is then its base).

    The base is ``base_scenario`` (default: the paper's Table III); ``scenario``, if set, must be that base. Both
    suites must hold scenarios of the base's K, or with ``wide`` of the wide distribution's K (a policy plays only
    the K it was trained for), and share none:
    ``val`` selects ``best/``, ``test`` is held out. Each mistake is one ValueError naming the flag."""
    if not args.randomize:
        return load_scenario(args.scenario), None
    base = _flag_scenario("--base-scenario", args.base_scenario)
    if args.scenario is not None and _flag_scenario("--scenario", args.scenario) != base:
        raise ValueError("--randomize: trains over draws around --base-scenario (default: the paper's Table III); "
                         "--scenario names one scenario to train on: leave it out, or give that file as "
                         "--base-scenario")
    ks = ScenarioRandomizer.wide().n_gds_of(base) if args.wide else (base.n_gds,)
    val, test = _flag_suite("--val-suite", args.val_suite, ks), _flag_suite("--test-suite", args.test_suite, ks)
    held_out = frozenset(fingerprint(e.scenario) for e in test.entries)
    shared = [e.id for e in val.entries if fingerprint(e.scenario) in held_out]
    if shared:
        raise ValueError(f"--val-suite {args.val_suite}: {len(shared)} of its scenarios ({', '.join(shared[:3])}"
                         f"{', ...' if len(shared) > 3 else ''}) are in the held-out --test-suite {args.test_suite}, "
                         "which training never sees; choose suites with no scenario in common")
    randomizer = ScenarioRandomizer.wide(exclude=held_out) if args.wide else ScenarioRandomizer(exclude=held_out)
    return base, Distribution(base, randomizer, val, test)


def _flag_scenario(flag: str, path: str | None) -> Scenario:
    """The scenario a flag names (None: the paper's default); a bad file is a ValueError naming the flag."""
    try:
        return load_scenario(path)
    except (ScenarioError, OSError) as exc:
        raise ValueError(f"{flag}: {exc}") from None


def _flag_suite(flag: str, name: str, ks: tuple[int, ...]) -> Suite:
    """The suite a flag names (:func:`uav_secure_env.suites.load_suite`), with scenarios of the K in ``ks`` (the base's,
    or the wide distribution's)."""
    try:
        suite = load_suite(name)
    except ValueError as exc:
        raise ValueError(f"{flag}: {str(exc).removeprefix('suite: ')}") from None
    wrong = [e for e in suite.entries if e.scenario.n_gds not in ks]
    if wrong:
        allowed = f"K = {ks[0]}" if len(ks) == 1 else f"K from {ks[0]} to {ks[-1]}"
        raise ValueError(f"{flag} {name}: {len(wrong)} of its {len(suite.entries)} scenarios ({wrong[0].id}, ...) "
                         f"have K = {wrong[0].scenario.n_gds} GDs, but the run trains for {allowed}; a policy plays "
                         f"only the K it was trained for: name a suite (a folder of scenario JSONs) of {allowed}")
    return suite


# --------------------------------------------------------------------------- the run folder, checkpoints, the model


def prepare_run_folder(run_dir: Path, args: Args) -> Path:
    """The run folder, ready for this run: a folder holds the files of one run only.

    A run resumed from its own checkpoint (``--resume`` inside ``--out``) continues in place; its earlier
    ``summary.json`` and ``report.md``, which a finished run leaves and ``--seeds`` reads, are removed until the run
    finishes again. Any other run needs a new folder, one that holds nothing but the run's own input files, or one
    holding a run that ``--force`` replaces whole; the folder is never one of the run's inputs and never another
    kind of output (:func:`uav_secure_env.outputs.claim_folder`)."""
    own = args.resume is not None and Path(args.resume).resolve().is_relative_to(run_dir.resolve())
    inputs = {"--config": args.config} if own else {"--config": args.config, "--resume": args.resume,
                                                   "--scenario": args.scenario, "--base-scenario": args.base_scenario}
    claim_folder(run_dir, "training run", inputs=inputs, replace=False)
    if own:
        for name in ("summary.json", "report.md"):
            (run_dir / name).unlink(missing_ok=True)
    elif folder_kind(run_dir) == "training run":
        state = "a finished" if (run_dir / "summary.json").is_file() else "an unfinished"
        if not args.force:
            raise OutputError(f"--out {run_dir}: holds {state} training run; continue it with --resume "
                              f"{run_dir / 'checkpoints' / 'latest'}, replace it with --force, or choose another --out")
        claim_folder(run_dir, "training run", inputs=inputs)  # replaced whole: it may hold no input
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    return run_dir


def _resume_source(path: str) -> tuple[Path, dict]:
    """The folder to resume from and its settings; a missing or damaged checkpoint is a one-line error."""
    try:
        src, settings, _, _ = read_agent_folder(path)
    except AgentError as exc:
        raise ValueError(f"--resume {path}: no model.zip there, or a damaged checkpoint (point it at a "
                         f"checkpoint or agent folder): {exc}") from None
    return src, settings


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
    """Save ``model`` (with its normalisation) as an agent folder at its step count."""
    env = model.get_env()
    save_agent(folder, model, env if isinstance(env, VecNormalize) else None, scenario,
               {**settings, "num_timesteps": int(model.num_timesteps)})


def build_model(args: Args, scenario, run_dir: Path, randomizer: ScenarioRandomizer | None = None,
                env_config: EnvConfig | None = None):
    """``(model, algorithm config)``: a new SB3 model on ``args.n_envs`` environments of ``scenario`` (with
    ``randomizer``, draws around it), or the checkpoint of ``args.resume`` continued on them."""
    cfg = args.algo_config()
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


# --------------------------------------------------------------------------- the report


def report(run_dir: Path, scenarios: dict[str, Scenario], args: Args, train_s: float, suite: str | None = None,
           held_out: Suite | None = None) -> str:
    """best/ and final/ against BCD through evaluate.py's report writer (:func:`agents.report.write_report`: the same
    grading rules, tables and figures) into ``run_dir/eval``; ``report.md`` gets the training's header and the
    summary, ``summary.json`` the per-policy figures that ``--seeds`` aggregates. With ``held_out`` (a run over the
    distribution: its test suite) best/ is graded on every scenario of it too, in both files."""
    specs = [dataclasses.replace(resolve_policy(str(run_dir / name)), name=name) for name in ("best", "final")]
    metrics = write_report(run_dir / "eval", scenarios, specs + [resolve_policy("bcd")], seed=0,
                           figures=len(scenarios) <= 8)
    overall = summarize_policies(metrics)
    hint, extra, lines = "", {}, []
    if suite is None:
        graded = f"on {args.scenario or 'the paper default scenario'}"
        ((tag, data),) = metrics.items()
        policies = {name: {"asse": m["asse"], "asse_exact": m["asse_exact"], "ratio_to_bcd": m["ratio_to_bcd"],
                           "ratio_to_bcd_exact": m["ratio_to_bcd_exact"], "feasible": m["feasible"],
                           "violations": {v["constraint"]: v["excess"] for v in m["violations"]}, "return": m["return"]}
                    for name, m in data["policies"].items()}
    else:
        graded = f"over the scenario distribution, graded on suite {suite} ({len(scenarios)} scenarios)"
        policies = {name: {"feasible": overall[name]["feasible"], "scenarios": len(scenarios),
                           "score": overall[name]["score"], "mean_ratio_feasible": overall[name]["mean_ratio"],
                           "ratios": {tag: data["policies"][name]["ratio_to_bcd"] for tag, data in metrics.items()},
                           "feasible_by_scenario": {tag: data["policies"][name]["feasible"]
                                                    for tag, data in metrics.items()}}
                    for name in ("best", "final")}
        if held_out is not None:
            line, extra["held_out"] = _held_out_grade(run_dir, held_out)
            lines = ["", line]
            hint = f" Its full report on the held-out suite: `python evaluate.py {run_dir / 'best'} bcd --suite " \
                   f"{args.test_suite}`."
    text = "\n".join([f"# {args.algo.upper()} against BCD", "",
                      f"Trained {graded}; seed {args.seed}; {_duration(train_s)} of training.{hint} The full report "
                      f"(per scenario, figures, plans) is {run_dir / 'eval' / 'report.md'}.", "",
                      summary_table(overall), *lines]) + "\n"
    atomic_write_text(run_dir / "report.md", text)
    atomic_write_text(run_dir / "summary.json", json.dumps({"args": summary_args(args), "train_s": train_s,
                                                            **({"suite": suite} if suite else {}),
                                                            "policies": policies, **extra}, indent=2) + "\n")
    return text


def _held_out_grade(run_dir: Path, suite: Suite) -> tuple[str, dict]:
    """best/ played on every scenario of the held-out ``suite`` against BCD: the report's line and its figures."""
    bcd, failed = bcd_references(suite.scenarios)  # a shipped suite's results are shipped with it
    grade = grade_on_suite(TrainedAgent.load(run_dir / "best"), {sid: suite.scenarios[sid] for sid in bcd}, bcd)
    n, mean, worst = len(bcd), grade.mean_graded, grade.worst
    line = (f"Held out: `best/` on suite {suite.name} ({n} scenarios, never drawn in training) against BCD: feasible "
            f"on {grade.n_feasible} of {n}, score {100 * grade.score:.1f} % (the mean ratio, 0 for an infeasible plan)"
            + (f", {100 * mean:.1f} % of BCD on the feasible plans, worst {100 * worst[1]:.1f} % ({worst[0]})"
               if mean is not None and worst else "") + "." + (" " + left_out_line(failed, suite.name) if failed
                                                                else ""))
    return line, {"suite": suite.name, "scenarios": n, "feasible": grade.n_feasible, "score": grade.score,
                  "mean_ratio_feasible": mean, "worst": list(worst) if worst else None, "ratios": grade.ratios,
                  "feasible_by_scenario": grade.feasible, "bcd_failed": failed}


def _duration(seconds: float) -> str:
    """``"42 s"`` below a minute, else ``"4.0 min"``."""
    return f"{seconds:.0f} s" if seconds < 60 else f"{seconds / 60:.1f} min"


# --------------------------------------------------------------------------- signals, the progress bar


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


def steps_trained(model, steps: int) -> int:
    """The environment steps SB3's ``model.learn(steps)`` actually takes: ``steps`` rounded up to whole rollouts
    (PPO: ``n_steps * n_envs``; SAC: ``train_freq`` vector steps of ``n_envs``), since it only stops between them
    (2,000,000 steps of PPO's 64 x 40 rollouts are 2,001,920)."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    if isinstance(model, OnPolicyAlgorithm):  # whole rollouts
        chunk = model.n_steps * model.n_envs
    else:  # off-policy: train_freq vector steps (a frequency in episodes has no fixed size: one vector step)
        freq = model.train_freq
        chunk = model.n_envs * (freq.frequency if getattr(freq.unit, "value", freq.unit) == "step" else 1)
    return -(-max(int(steps), 0) // chunk) * chunk


class WholeRolloutsProgressBar(ProgressBarCallback):
    """SB3's progress bar whose total is the steps ``learn`` actually takes (:func:`steps_trained`), so it ends at its
    total (SB3's own counts ``total_timesteps`` and ends past it, at 2,001,920 / 2,000,000)."""

    def _on_training_start(self) -> None:
        from stable_baselines3.common.callbacks import tqdm

        self.pbar = tqdm(total=steps_trained(self.model, self.locals["total_timesteps"] - self.model.num_timesteps))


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


def register_stack_dump() -> None:
    """``kill -USR1 PID`` prints every thread's stack to the process's stderr (POSIX; a diagnostic only)."""
    if hasattr(signal, "SIGUSR1") and sys.__stderr__ is not None:
        faulthandler.register(signal.SIGUSR1, file=sys.__stderr__, all_threads=True)


# --------------------------------------------------------------------------- training


def train(args: Args, given: Iterable[str] | None = None) -> TrainResult:
    """Train as ``python train.py`` does with these settings (see the module docstring); the run folder and exit
    status. ``given``: the field paths set on purpose (see :func:`resolve`; None: those that differ from
    ``Args()``'s), which win over a resumed run's settings and go to each seed's run with ``seeds``."""
    given = _differing(args) if given is None else set(given)
    args = resolve(args, given)
    if args.seeds is not None:  # one run per seed, then their aggregate
        from .seeds import default_out, train_flags, train_seeds

        out = Path(args.out or default_out(args.algo, args.randomize))
        if args.backend == "jax" and args.ray is not None:
            raise ValueError("--ray: the JAX backend trains the seeds in one process (one vmap); leave --ray out")
        in_process = (lambda runs: _train_jax_seeds(args, runs)) if args.backend == "jax" else None
        return TrainResult(out, train_seeds(args.seeds, train_flags(args, given), out, summary_args(args),
                                            summary_args(Args()), force=args.force, use_ray=args.ray is not None,
                                            ray_address=args.ray or None, in_process=in_process))
    warnings.filterwarnings("ignore", message="rich is experimental")  # SB3's progress bar uses tqdm.rich
    torch.set_num_threads(args.torch_threads)
    scenario, dist = scenarios_of(args)
    kind = ("general-" if args.randomize else "") + ("quick-" if args.quick else "")  # never over a full run's
    run_dir = prepare_run_folder(Path(args.out or f"runs/{args.algo}-{kind}seed{args.seed}"), args)
    settings = run_settings(args)
    randomizer = dist.randomizer if dist else None
    evaluator = _grading(args, scenario, run_dir, settings, dist, announce=True)
    if args.backend == "jax":
        runs = {args.seed: (run_dir, evaluator, settings)}
        steps, first_step, train_s, interrupted = _train_jax(args, scenario, runs, randomizer)
        return TrainResult(run_dir, _finish(args, scenario, run_dir, dist, steps, first_step, train_s, interrupted))
    model, _ = build_model(args, scenario, run_dir, randomizer, args.env)
    checkpoints = CheckpointEvery(run_dir / "checkpoints" / "latest", args.checkpoint_freq, scenario, settings)
    first_step = int(model.num_timesteps)  # > 0 for a resumed run
    remaining = max(args.total_timesteps - first_step, 0)
    start = time.perf_counter()
    _received.clear()
    previous = {s: signal.signal(s, _interrupt) for s in _SIGNALS}
    try:
        model.learn(total_timesteps=remaining, callback=CallbackList([evaluator, checkpoints, _StopOnSignal(),
                                                                      WholeRolloutsProgressBar()]),
                    reset_num_timesteps=not args.resume, tb_log_name=args.algo)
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
    if not interrupted:
        evaluator.evaluate()  # a last point on the learning curve (and best/ if it is the best)
    return TrainResult(run_dir, _finish(args, scenario, run_dir, dist, int(model.num_timesteps), first_step, train_s,
                                        interrupted))


def _grading(args: Args, scenario: Scenario, run_dir: Path, settings: dict, dist: Distribution | None,
             announce: bool = False):
    """The callback that grades the deterministic policy during training: on the val suite of ``dist`` against BCD's
    results (a shipped suite's are shipped with it), or on ``scenario`` against BCD's; ``announce`` prints what the
    run trains and against what."""
    what = f"{args.algo.upper()}{' (jax)' if args.backend == 'jax' else ''}"
    if dist is not None:
        if announce and dist.val.version is None:
            print(f"solving BCD on the {len(dist.val.entries)} scenarios of suite {dist.val.name} (cached after the "
                  "first time) ...", flush=True)
        bcd_val, failed = bcd_references(dist.val.scenarios)
        if failed and announce:
            print(left_out_line(failed, dist.val.name), flush=True)
        if announce:
            around = f" around {args.base_scenario}" if args.base_scenario else ""
            print(f"training {what} over the scenario distribution{around} for {args.total_timesteps:,} steps, graded "
                  f"on suite {dist.val.name} ({len(bcd_val)} scenarios, BCD mean ASSE "
                  f"{sum(bcd_val.values()) / len(bcd_val):.4f} bps/Hz) -> {run_dir}", flush=True)
        return SuiteEvalCallback(scenario, {sid: dist.val.scenarios[sid] for sid in bcd_val}, bcd_val,
                                 args.eval_freq, run_dir, settings,
                                 restore_best=bool(args.resume))
    if announce:
        print("solving BCD for the benchmark (cached after the first time) ...", flush=True)
    bcd = solve(scenario)
    if announce:
        print(f"BCD ASSE {bcd.asse:.4f} bps/Hz; training {what} for {args.total_timesteps:,} steps -> {run_dir}",
              flush=True)
    return BCDEvalCallback(scenario, bcd.asse, args.eval_freq, run_dir, settings, restore_best=bool(args.resume))


def _finish(args: Args, scenario: Scenario, run_dir: Path, dist: Distribution | None, steps: int, first_step: int,
            train_s: float, interrupted: bool) -> int:
    """The end of a run, either backend: the line to resume an interrupted one (its exit code), else the report."""
    if interrupted:
        print(f"saved {run_dir / 'checkpoints' / 'latest'} at {steps:,} steps; continue with "
              f"`python train.py --resume {run_dir / 'checkpoints' / 'latest'}`", flush=True)
        return 128 + (_received[-1] if _received else signal.SIGINT)
    print(_report_of(run_dir, scenario, args, train_s, dist))
    done = steps - first_step  # this run's steps, not those of the run it resumed
    earlier = f" (of {steps:,} in all)" if first_step else ""
    print(f"wrote {run_dir / 'report.md'}; {done:,} steps{earlier} in {_duration(train_s)}"
          + (f" ({done / train_s:,.0f} steps/s)" if done and train_s > 0 else ""))
    return 0


def _report_of(run_dir: Path, scenario: Scenario, args: Args, train_s: float, dist: Distribution | None) -> str:
    if dist is not None:
        return report(run_dir, dist.val.scenarios, args, train_s, dist.val.name, held_out=dist.test)
    return report(run_dir, {Path(args.scenario).stem if args.scenario else "paper": scenario}, args, train_s)


def _train_jax(args: Args, scenario: Scenario, runs: dict, randomizer) -> tuple[int, int, float, bool]:
    """Train ``runs`` (seed: (run folder, grading callback, settings)) with the JAX backend (agents/jax_run.py) in
    one process; ``(steps, first step, training seconds, interrupted)``. Signals end it after the chunk running."""
    from .jax_run import STATE_FILE, JaxRun, spread_over_cores, train as train_jax

    spread_over_cores(len(runs))  # before the first JAX computation (importing jax_env makes its constants)
    from uav_secure_env.jax_env import DualUAVSecureJaxEnv  # (the jax extra: its ImportError names it)

    env = DualUAVSecureJaxEnv(scenario, config=args.env, randomizer=randomizer,
                              k_max=wide_k_max() if args.wide else None)
    params = env.params_of(scenario) if randomizer is None else env.bank(
        randomizer, args.jax_bank, seed=args.seed,
        jobs=args.jax_bank_jobs or (usable_cores() if args.jax_bank >= BANK_JOBS_FROM else 1))
    resume_from = None
    if args.resume:
        resume_from, _ = _resume_source(args.resume)
        if not (resume_from / STATE_FILE).is_file():
            raise ValueError(f"--resume {args.resume}: no {STATE_FILE} there (a checkpoint of the sb3 backend: resume "
                             f"it with --backend sb3)")
    jax_runs = {seed: JaxRun(seed, Path(run_dir), evaluator, settings)
                for seed, (run_dir, evaluator, settings) in runs.items()}
    _received.clear()
    previous = {s: signal.signal(s, _interrupt) for s in _SIGNALS}
    try:
        steps, train_s, interrupted, first_step = train_jax(
            args.ppo, env, params, scenario, jax_runs, total_timesteps=args.total_timesteps, n_envs=args.n_envs,
            eval_freq=args.eval_freq, checkpoint_freq=args.checkpoint_freq, env_config=args.env,
            stop=lambda: bool(_received), resume_from=resume_from, save_guard=_SignalsDeferred)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if interrupted:
        print("\ninterrupted: saved the training state", file=sys.stderr)
    return steps, first_step, train_s, interrupted


def _train_jax_seeds(args: Args, runs: dict[int, Path]) -> dict[int, str]:
    """``--seeds`` with the JAX backend: every seed's run in one process (agents.seeds.train_seeds' ``in_process``);
    the seeds that failed (none, or all: they train together)."""
    scenario, dist = scenarios_of(args)
    setup, own_args = {}, {}
    for seed, run_dir in runs.items():
        if run_dir.exists():  # train_seeds claimed it: an unfinished or --force'd run, replaced whole
            shutil.rmtree(run_dir)
        run_dir.mkdir(parents=True)
        own_args[seed] = one = dataclasses.replace(args, seed=seed, out=str(run_dir), seeds=None, force=False)
        settings = run_settings(one)
        setup[seed] = (run_dir, _grading(one, scenario, run_dir, settings, dist), settings)
    steps, _, train_s, interrupted = _train_jax(args, scenario, setup, dist.randomizer if dist else None)
    if interrupted:
        raise KeyboardInterrupt
    for seed, (run_dir, _, _) in setup.items():
        _report_of(run_dir, scenario, own_args[seed], train_s / len(setup), dist)  # training time: a share
    return {}
