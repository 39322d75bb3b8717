"""Train a PPO or SAC agent on DualUAVSecure-v0 and grade it against the BCD benchmark policy.

    python train.py                      # PPO, paper scenario, default budget, report against BCD
    python train.py --algo sac --seed 1  # SAC
    python train.py --quick              # about a minute, for trying things out
    python train.py --randomize          # over the scenario distribution, selected on the val suite
    python train.py --randomize --base-scenario my.json --val-suite my_val/ --test-suite my_test/   # another one
    python train.py --randomize --env.enforce-budgets --env.gd-order x --env.residual-to tour-climb \\
        --env.distance-penalty 100 --ppo.anneal-lr --total-timesteps 4000000
                                         # one seed of models/ppo-general, the generalist (docs/generalist.md)
    python train.py --config models/ppo-general/seed0/settings.json --seed 5   # the same recipe, another seed
    python train.py --seeds 0 1 2 3 4 --config models/ppo-general/seed0/settings.json   # its five seeds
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
``uav_secure_env.EnvConfig``); ``settings.json`` in each saved agent records all of them. A mistake on the command
line is one line, ``error: ... (see python train.py --help)``; a bug keeps its traceback. From Python:
``from agents.training import Args, train; train(Args(quick=True))`` (:mod:`agents.training`).

With ``--randomize`` every environment draws a new scenario from ``ScenarioRandomizer()`` at each reset, around
``--base-scenario`` (default: the paper's Table III) and never one of the held-out ``--test-suite``'s (default
``test``); the periodic evaluation grades the deterministic policy on every scenario of ``--val-suite`` (default
``val``) against its BCD result (shipped with a shipped suite), ``best/`` keeps the policy feasible on the most of
them and, among those, with the best mean ratio (0 for an infeasible plan), and the report is over the val suite, with
``best/``'s grade on the held-out suite beside it (its full report: ``python evaluate.py RUN/best bcd --suite test``).
A suite is a shipped one's name or a folder of scenario JSONs with the base's K.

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

import os
import signal
import sys


def _interrupted_while_loading(signum, frame):
    """Ctrl-C while torch and SB3 load: one line and exit code 130, as run_cli does later, not a traceback. The
    process ends at once (``os._exit``; nothing is written yet): an exception raised here, inside a C extension's
    import, would come out as that import's ImportError and its traceback."""
    sys.stderr.write("\ninterrupted\n")
    sys.stderr.flush()
    os._exit(130)


if __name__ == "__main__":
    signal.signal(signal.SIGINT, _interrupted_while_loading)

from agents.training import (Args, WholeRolloutsProgressBar, args_from_config, prepare_run_folder,  # noqa: E402
                             register_stack_dump, resolve, run_settings, steps_trained, summary_args, train)
from uav_secure_env.cli import run_cli, tyro_cli  # noqa: E402

if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)  # loaded: Ctrl-C is a KeyboardInterrupt again

#: this command's functions, and the public names of agents.training that tests and scripts have long read from here
__all__ = ["main", "parse", "parse_args", "read_command_line", "Args", "train", "resolve", "run_settings",
           "summary_args", "prepare_run_folder", "steps_trained", "WholeRolloutsProgressBar"]


def read_command_line(argv: list[str] | None = None) -> tuple[Args, set[str]]:
    """The settings on the command line (``--config``'s file first, flags given win) and the field paths given.

    A bare ``--ray`` (last, or before another flag) is ``--ray ""``: a local Ray instance. With ``--seeds`` a
    ``--config`` file's ``seed`` (a run's settings.json names one) is not counted as given: the seeds replace it."""
    argv = list(sys.argv[1:] if argv is None else argv)
    for i, token in enumerate(argv):
        if token == "--ray" and (i + 1 == len(argv) or argv[i + 1].startswith("--")):
            argv.insert(i + 1, "")
            break
    defaults, given = Args(), set()
    config = _config_path(argv)
    if config is not None:
        defaults, given = args_from_config(config)
    args, flags = tyro_cli(Args, argv, default=defaults, prog="python train.py", description=__doc__)
    if "seeds" in flags:
        given.discard("seed")
    return args, given | flags


def _config_path(argv: list[str]) -> str | None:
    """The value of ``--config`` in ``argv``, read before tyro parses the rest with the file's values as defaults."""
    for i, token in enumerate(argv):
        if token == "--config" and i + 1 < len(argv):
            return argv[i + 1]
        if token.startswith("--config="):
            return token.split("=", 1)[1]
    return None


def parse(argv: list[str] | None = None) -> tuple[Args, set[str]]:
    """The settings of a run, resolved (:func:`agents.training.resolve`), and the field paths given."""
    args, given = read_command_line(argv)
    return resolve(args, given), given


def parse_args(argv: list[str] | None = None) -> Args:
    """The settings of a run (:func:`parse` without the given flags)."""
    return parse(argv)[0]


def main(argv: list[str] | None = None) -> int:
    args, given = read_command_line(argv)
    register_stack_dump()
    return train(args, given).code


if __name__ == "__main__":
    run_cli(main)
