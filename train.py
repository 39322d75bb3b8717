"""Train a PPO or SAC agent on DualUAVSecure-v0 and grade it against the BCD benchmark policy.

    python train.py                      # PPO, paper scenario, default budget, report against BCD
    python train.py --algo sac --seed 1  # SAC
    python train.py --quick              # about a minute, for trying things out
    python train.py --randomize          # over the scenario distribution, selected on the val suite
    python train.py --randomize --env.enforce-budgets --env.gd-order x --env.residual-to tour-climb \\
        --env.distance-penalty 100 --ppo.anneal-lr --total-timesteps 4000000
                                         # one seed of models/ppo-general, the generalist (README)
    python train.py --config models/ppo-general/seed0/settings.json --seed 5   # the same recipe, another seed
    python train.py --ppo.learning-rate 1e-4 --ppo.net-arch 128 128 --env.energy-penalty 20   # any setting
    python train.py --resume runs/ppo-seed0/checkpoints/latest
    python train.py --seeds 0 1 2 3 4    # five runs one after the other and their aggregate (agents/seeds.py)
    python train.py --backend jax --seeds 0 1 2 3 4 5 6 7   # PPO compiled with the JAX environment, seeds in one vmap

A run folder (``--out``, default ``runs/<algo>[-general][-quick]-seed<seed>``) receives: ``best/`` and ``final/``
(saved agents: model, normalisation, scenario, settings), ``checkpoints/latest`` (overwritten
every ``--checkpoint-freq`` steps and on Ctrl-C or SIGTERM, which end training at the next
environment step; a second one forces it), ``learning_curve.csv`` (deterministic ASSE against BCD
over training), TensorBoard logs in ``tb/``, and ``report.md`` / ``summary.json`` with the final
comparison against BCD. ``kill -USR1 PID`` prints every thread's stack to stderr, for a run that seems stuck.
Every setting is a flag (``python train.py --help`` lists them with their defaults): the run's own (``Args``), the
algorithm's hyperparameters (``--ppo.*``, ``--sac.*``: ``agents.config``) and the environment's (``--env.*``:
``uav_secure_env.EnvConfig``); ``settings.json`` in each saved agent records all of them.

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

With ``--backend jax`` (the jax extra) PPO runs as one compiled program with the JAX environment
(:mod:`agents.jax_ppo`, :mod:`agents.jax_run`): the same hyperparameters and normalisation, graded between chunks of
``--eval-freq`` steps by the same callbacks, saved as SB3 agent folders (so ``evaluate.py`` and the reports read them
as any other), checkpoints that ``--resume`` continues exactly; ``--seeds`` then trains every seed in one process, in
one ``vmap``. With ``--randomize`` the resets draw from ``--jax-bank`` scenarios drawn once from the randomizer.
"""

from __future__ import annotations

import contextlib
import dataclasses
import faulthandler
import io
import json
import os
import shutil
import signal
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Literal


def _interrupted_while_loading(signum, frame):
    """Ctrl-C while torch and SB3 load: one line and exit code 130, as run_cli does later, not a traceback."""
    sys.stderr.write("\ninterrupted\n")
    raise SystemExit(130)


if __name__ == "__main__":
    signal.signal(signal.SIGINT, _interrupted_while_loading)

import torch  # noqa: E402
from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ProgressBarCallback  # noqa: E402
from stable_baselines3.common.vec_env import VecNormalize  # noqa: E402

from agents.agent import (NORMALIZED_KEY, SCENARIO_FILE, VECNORMALIZE_FILE, AgentError, load_model,  # noqa: E402
                          load_vec_normalize, read_agent_folder, save_agent)
from agents.callbacks import BCDEvalCallback, SuiteEvalCallback  # noqa: E402
from agents.config import PPOConfig, SACConfig, config_for  # noqa: E402
from agents.config_file import read_config_file  # noqa: E402
from agents.factory import make_vec_env  # noqa: E402
from agents.report import resolve_policy, summarize_policies, summary_table, write_report  # noqa: E402
from solvers import solve  # noqa: E402
from uav_secure_env import EnvConfig, Scenario, ScenarioRandomizer  # noqa: E402
from uav_secure_env.cli import load_scenario, run_cli  # noqa: E402
from uav_secure_env.outputs import OutputError, claim_folder, folder_kind  # noqa: E402
from uav_secure_env.suites import held_out_fingerprints, shipped_suite  # noqa: E402
from uav_secure_env.scenario import atomic_write_text  # noqa: E402

if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)  # loaded: Ctrl-C is a KeyboardInterrupt again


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
    """JSON or YAML file of settings ({"ppo": {"learning_rate": 1e-4}, "env": {...}}) or a run's settings.json"""
    quick: bool = False
    """about a minute: 20,000 steps, evaluation every 5,000, checkpoints every 10,000 (flags given win)"""
    randomize: bool = False
    """train over the scenario distribution (a ScenarioRandomizer() draw per reset), selected on the val suite"""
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


#: Most environments a run steps at once (PPO's default is 64; the native vector environment bounds its own tables).
MAX_N_ENVS = 65_536
#: the nested configurations of Args, each a frozen dataclass
_SECTIONS = ("ppo", "sac", "env")

#: settings a resumed run takes from its checkpoint unless the flag is given (``scenario`` comes from its
#: scenario.json, the algorithm's and the environment's configurations from its settings), so that ``--resume``
#: alone continues the same run to the same final step count
_INHERITED = ("algo", "backend", "jax_bank", "total_timesteps", "seed", "n_envs", "vec_env", "out", "eval_freq",
              "checkpoint_freq", "torch_threads", "randomize")

#: keys of a run's settings.json that record the run rather than set it: a --config file ignores them
_RECORDED_ONLY = ("out", "resume", "num_timesteps", "best_eval", NORMALIZED_KEY, "config_file", "seeds", "ray",
                  "force", "enforce_budgets", "gd_order", "residual_to")


def _given_flags(argv: list[str]) -> set[str]:
    """The settings named on the command line, as field paths (``seed``, ``ppo.learning_rate``, ``env.gd_order``).

    tyro has validated ``argv`` already; a flag is ``--name``, ``--name=value``, ``--no-name`` or ``--sec.no-name``
    (a boolean set to false), with dashes for underscores."""
    fields = {f.name: f for f in dataclasses.fields(Args)}
    paths = {name for name in fields if name not in _SECTIONS}
    for section in _SECTIONS:
        paths |= {f"{section}.{f.name}" for f in dataclasses.fields(fields[section].default)}
    given = set()
    for token in argv:
        if not token.startswith("--") or token == "--":
            continue
        name = token[2:].split("=", 1)[0].replace("-", "_")
        head, dot, leaf = name.rpartition(".")
        if name not in paths and leaf.startswith("no_"):
            name = head + dot + leaf[3:]
        if name in paths:
            given.add(name)
    return given


def _bare_ray(argv: list[str]) -> list[str]:
    """``--ray`` without an address (last, or before another flag) is ``--ray ""``: a local Ray instance."""
    out = list(argv)
    for i, token in enumerate(out):
        if token == "--ray" and (i + 1 == len(out) or out[i + 1].startswith("--")):
            out.insert(i + 1, "")
            break
    return out


def _config_path(argv: list[str]) -> str | None:
    """The value of ``--config`` in ``argv`` (read before tyro parses the rest with the file's values as defaults)."""
    for i, token in enumerate(argv):
        if token == "--config" and i + 1 < len(argv):
            return argv[i + 1]
        if token.startswith("--config="):
            return token.split("=", 1)[1]
    return None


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


def _one_line_usage_error(box: str) -> str:
    """tyro's boxed usage error as one line, ``error: ... (see python train.py --help)``, as the project's other
    command lines report theirs: the box's message (after its title, up to the first blank line or rule) and the
    first flag of a "Perhaps you meant" list. tyro draws the box in Unicode or, on a plain stream, in ASCII; text
    that is not such a box is returned unchanged."""
    rows = [line.strip().strip("\u2502\u256d\u2570\u256e\u256f|").strip() for line in box.splitlines()[1:]]

    def is_rule(row: str) -> bool:
        return bool(row) and set(row) <= set("\u2500\u2501-=+ ")

    while rows and is_rule(rows[0]):
        rows.pop(0)
    message = []
    for row in rows:
        if not row or is_rule(row):
            break
        message.append(row)
    if not message:
        return box.rstrip("\n")
    text = " ".join(message)
    if "Perhaps you meant:" in rows and rows.index("Perhaps you meant:") + 1 < len(rows):
        text += f"; did you mean {rows[rows.index('Perhaps you meant:') + 1].split()[0]}?"
    text = text[0].lower() + text[1:] if text.startswith("Error parsing") else text
    return f"error: {text} (see python train.py --help)"


def parse(argv: list[str] | None = None) -> tuple[Args, set[str]]:
    """The settings of a run and the field paths given (on the command line or in ``--config``'s file)."""
    import tyro

    argv = _bare_ray(list(sys.argv[1:] if argv is None else argv))
    defaults, given = Args(), set()
    config = _config_path(argv)
    if config is not None:
        values = read_config_file(config, Args, _SECTIONS, _RECORDED_ONLY)
        try:
            defaults, given = _with_values(defaults, values), _paths(values)
        except ValueError as exc:  # a section's range (ppo.gamma, env.it_penalty, ...): named with the file
            raise ValueError(f"--config {config}: {exc}") from None
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured):
            args = tyro.cli(Args, args=argv, default=defaults, prog="python train.py", description=__doc__)
    except SystemExit as exc:
        text = captured.getvalue()
        sys.stderr.write(_one_line_usage_error(text) + "\n" if exc.code not in (0, None) and text else text)
        raise
    flags = _given_flags(argv)
    if "seeds" in flags:  # a run's settings.json as --config names its seed: --seeds replaces it
        given.discard("seed")
    given |= flags
    for name in ("scenario", "out", "resume"):  # an unset shell variable is an error, never "not given"
        if isinstance(getattr(args, name), str) and not getattr(args, name).strip():
            raise ValueError(f"--{name}: must be a path, got an empty string")
    _check_seeds(args, given, flags)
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
        args.scenario = str(src / SCENARIO_FILE)
    if args.total_timesteps is None:
        args.total_timesteps = config_for(args.algo).default_timesteps
    if args.n_envs is None:
        args.n_envs = config_for(args.algo).default_n_envs
    if args.backend == "jax" and args.algo != "ppo":
        raise ValueError(f"--backend jax: trains PPO only (--algo ppo), got --algo {args.algo}")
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
    return args, given


def parse_args(argv: list[str] | None = None) -> Args:
    """The settings of a run (:func:`parse` without the given flags)."""
    return parse(argv)[0]


def summary_args(args: Args) -> dict:
    """``args`` as JSON data (tuples as lists), as summary.json records them and ``--seeds`` compares them."""
    return json.loads(json.dumps(dataclasses.asdict(args)))


def run_settings(args: Args) -> dict:
    """A run's settings.json: every setting, the algorithm's configuration as ``config`` and the environment's as
    ``env_config`` (the keys agent folders are read by), the ``--config`` file as ``config_file``."""
    top = {f.name: getattr(args, f.name) for f in dataclasses.fields(Args) if f.name not in (*_SECTIONS, "config")}
    return {**top, "config_file": args.config, "config": dataclasses.asdict(args.algo_config()),
            "env_config": dataclasses.asdict(args.env)}


def _check_seeds(args: Args, given: set[str], flags: set[str]) -> None:
    """--seeds: distinct integers >= 0, not with --seed or --resume (``flags``: on the command line); --ray only with
    it (``given``: also in a --config file)."""
    if args.seeds is None:
        if "ray" in given:
            raise ValueError("--ray: only with --seeds (several runs)")
        return
    seeds = args.seeds
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds: must be distinct integers >= 0, got {' '.join(map(str, seeds)) or 'none'}")
    for name in ("seed", "resume"):
        if name in flags:
            raise ValueError(f"--seeds: not with --{name} (each seed is a fresh run; resume one run by its folder)")


def prepare_run_folder(run_dir: Path, args: Args) -> Path:
    """The run folder, ready for this run: a folder holds the files of one run only.

    A run resumed from its own checkpoint (``--resume`` inside ``--out``) continues in place; its earlier
    ``summary.json`` and ``report.md``, which a finished run leaves and ``--seeds`` reads, are removed until the run
    finishes again. Any other run needs a new folder, one that holds nothing but the run's own input files, or one
    holding a run that ``--force`` replaces whole; the folder is never one of the run's inputs and never another
    kind of output (:func:`uav_secure_env.outputs.claim_folder`)."""
    own = args.resume is not None and Path(args.resume).resolve().is_relative_to(run_dir.resolve())
    inputs = {"--config": args.config} if own else {"--config": args.config, "--resume": args.resume,
                                                   "--scenario": args.scenario}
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
    env = model.get_env()
    save_agent(folder, model, env if isinstance(env, VecNormalize) else None, scenario,
               {**settings, "num_timesteps": int(model.num_timesteps)})


def build_model(args: Args, scenario, run_dir: Path, randomizer: ScenarioRandomizer | None = None,
                env_config: EnvConfig | None = None):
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
    atomic_write_text(run_dir / "summary.json", json.dumps({"args": summary_args(args), "train_s": train_s,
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


def _register_stack_dump() -> None:
    """``kill -USR1 PID`` prints every thread's stack to the process's stderr (POSIX; a diagnostic only)."""
    if hasattr(signal, "SIGUSR1") and sys.__stderr__ is not None:
        faulthandler.register(signal.SIGUSR1, file=sys.__stderr__, all_threads=True)


def main(argv: list[str] | None = None) -> int:
    args, given = parse(argv)
    if args.seeds is not None:  # one run per seed, then their aggregate
        from agents.seeds import default_out, train_flags, train_seeds

        out = Path(args.out or default_out(args.algo, args.randomize))
        if args.backend == "jax" and args.ray is not None:
            raise ValueError("--ray: the JAX backend trains the seeds in one process (one vmap); leave --ray out")
        in_process = (lambda runs: _train_jax_seeds(args, runs)) if args.backend == "jax" else None
        return train_seeds(args.seeds, train_flags(args, given), out, summary_args(args), summary_args(Args()),
                           force=args.force, use_ray=args.ray is not None, ray_address=args.ray or None,
                           in_process=in_process)
    warnings.filterwarnings("ignore", message="rich is experimental")  # SB3's progress bar uses tqdm.rich
    torch.set_num_threads(args.torch_threads)
    _register_stack_dump()
    scenario = load_scenario(args.scenario)
    if args.randomize and scenario != Scenario.paper_default():
        raise ValueError("--randomize: trains over ScenarioRandomizer() around the paper's default scenario; "
                         "leave --scenario out")
    kind = ("general-" if args.randomize else "") + ("quick-" if args.quick else "")  # never over a full run's
    run_dir = prepare_run_folder(Path(args.out or f"runs/{args.algo}-{kind}seed{args.seed}"), args)
    env_config = args.env
    settings = run_settings(args)
    randomizer, suite = _randomizer_and_suite(args, scenario)
    evaluator = _grading(args, scenario, run_dir, settings, suite, announce=True)
    if args.backend == "jax":
        steps, first_step, train_s, interrupted = _train_jax(args, scenario, {args.seed: (run_dir, evaluator, settings)},
                                                             randomizer)
        return _finish(args, scenario, run_dir, suite, steps, first_step, train_s, interrupted)
    model, _ = build_model(args, scenario, run_dir, randomizer, env_config)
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
    return _finish(args, scenario, run_dir, suite, int(model.num_timesteps), first_step, train_s, interrupted)


def _randomizer_and_suite(args: Args, scenario: Scenario):
    """``(randomizer, suite)``: with --randomize the draws (never a test-suite scenario) and the val suite graded on;
    else ``(None, None)``."""
    if not args.randomize:
        return None, None
    return ScenarioRandomizer(exclude=held_out_fingerprints()), shipped_suite("val")


def _grading(args: Args, scenario: Scenario, run_dir: Path, settings: dict, suite, announce: bool = False):
    """The callback that grades the deterministic policy during training: on the val suite (``suite``) against its
    shipped BCD results, or on ``scenario`` against BCD's; ``announce`` prints what the run trains and against what."""
    what = f"{args.algo.upper()}{' (jax)' if args.backend == 'jax' else ''}"
    if suite is not None:
        bcd_val = {sid: solve(s).asse for sid, s in suite.scenarios.items()}  # shipped with the suite
        if announce:
            print(f"training {what} over the scenario distribution for {args.total_timesteps:,} steps, graded on "
                  f"suite val ({len(bcd_val)} scenarios, BCD mean ASSE {sum(bcd_val.values()) / len(bcd_val):.4f} "
                  f"bps/Hz) -> {run_dir}", flush=True)
        return SuiteEvalCallback(scenario, suite.scenarios, bcd_val, args.eval_freq, run_dir, settings,
                                 restore_best=bool(args.resume))
    if announce:
        print("solving BCD for the benchmark (cached after the first time) ...", flush=True)
    bcd = solve(scenario)
    if announce:
        print(f"BCD ASSE {bcd.asse:.4f} bps/Hz; training {what} for {args.total_timesteps:,} steps -> {run_dir}",
              flush=True)
    return BCDEvalCallback(scenario, bcd.asse, args.eval_freq, run_dir, settings, restore_best=bool(args.resume))


def _finish(args: Args, scenario: Scenario, run_dir: Path, suite, steps: int, first_step: int, train_s: float,
            interrupted: bool) -> int:
    """The end of a run, either backend: the line to resume an interrupted one (its exit code), else the report."""
    if interrupted:
        print(f"saved {run_dir / 'checkpoints' / 'latest'} at {steps:,} steps; continue with "
              f"`python train.py --resume {run_dir / 'checkpoints' / 'latest'}`", flush=True)
        return 128 + (_received[-1] if _received else signal.SIGINT)
    print(_report_of(run_dir, scenario, args, train_s, suite))
    done = steps - first_step  # this run's steps, not those of the run it resumed
    earlier = f" (of {steps:,} in all)" if first_step else ""
    print(f"wrote {run_dir / 'report.md'}; {done:,} steps{earlier} in {_duration(train_s)}"
          + (f" ({done / train_s:,.0f} steps/s)" if done and train_s > 0 else ""))
    return 0


def _report_of(run_dir: Path, scenario: Scenario, args: Args, train_s: float, suite) -> str:
    if suite is not None:
        return report(run_dir, suite.scenarios, args, train_s, suite.name)
    return report(run_dir, {Path(args.scenario).stem if args.scenario else "paper": scenario}, args, train_s)


def _train_jax(args: Args, scenario: Scenario, runs: dict, randomizer) -> tuple[int, int, float, bool]:
    """Train ``runs`` (seed: (run folder, grading callback, settings)) with the JAX backend (agents/jax_run.py) in
    one process; ``(steps, first step, training seconds, interrupted)``. Signals end it after the chunk running."""
    from agents.jax_run import STATE_FILE, JaxRun, spread_over_cores, train

    spread_over_cores(len(runs))  # before the first JAX computation (importing jax_env makes its constants)
    from uav_secure_env.jax_env import DualUAVSecureJaxEnv  # (the jax extra: its ImportError names it)

    env = DualUAVSecureJaxEnv(scenario, config=args.env, randomizer=randomizer)
    params = env.params_of(scenario) if randomizer is None else env.bank(randomizer, args.jax_bank, seed=args.seed)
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
        steps, train_s, interrupted, first_step = train(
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
    scenario = load_scenario(args.scenario)
    randomizer, suite = _randomizer_and_suite(args, scenario)
    setup, own_args = {}, {}
    for seed, run_dir in runs.items():
        if run_dir.exists():  # train_seeds claimed it: an unfinished or --force'd run, replaced whole
            shutil.rmtree(run_dir)
        run_dir.mkdir(parents=True)
        own_args[seed] = one = dataclasses.replace(args, seed=seed, out=str(run_dir), seeds=None, force=False)
        settings = run_settings(one)
        setup[seed] = (run_dir, _grading(one, scenario, run_dir, settings, suite), settings)
    steps, _, train_s, interrupted = _train_jax(args, scenario, setup, randomizer)
    if interrupted:
        raise KeyboardInterrupt
    for seed, (run_dir, _, _) in setup.items():
        _report_of(run_dir, scenario, own_args[seed], train_s / len(setup), suite)  # training time: a share
    return {}


if __name__ == "__main__":
    run_cli(main)
