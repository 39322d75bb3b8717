"""PPO settings for the generalist (``models/ppo-general``), one run per variant and seed, selected on ``val``.

Run: ``python scripts/tune_general.py --variant net_128x128 --seed 0 [--total-timesteps 6000000]``.

Each variant changes fields of :class:`agents.config.PPOConfig`; the run is ``train.py`` with the
generalist's flags (``--randomize --enforce-budgets --gd-order x --residual-to tour``) into
``runs/general-<variant>-seed<seed>`` (or ``--out``), so it writes the same folder, learning curve,
``best/`` (selected on the ``val`` suite) and report, and its ``settings.json`` records the changed
configuration. Compare variants on their ``val`` grades (``report.md``); grade only the chosen one on
``test`` (``python evaluate.py RUN/best bcd --suite test``). train.py's command line cannot set
PPOConfig's fields yet (issue #16), hence this script.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import train  # noqa: E402
from agents.config import PPOConfig  # noqa: E402

#: the flags of models/ppo-general (README), less the step budget
GENERALIST_FLAGS = ["--randomize", "--enforce-budgets", "--gd-order", "x", "--residual-to", "tour"]

#: name -> PPOConfig changes
VARIANTS = {
    "shipped": {},
    "net_128x128": {"net_arch": (128, 128)},  # more capacity for many layouts; ~2x the update cost
    "log_std_-1.5": {"log_std_init": -1.5},  # narrower exploration around the tour's plan
    "rollout_10240": {"rollout_size": 10_240, "batch_size": 2_560},  # 4 episodes per environment per update
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variant", required=True, choices=list(VARIANTS), help="the PPOConfig changes")
    parser.add_argument("--seed", type=int, default=0, help="the run's seed (default: 0)")
    parser.add_argument("--total-timesteps", type=int, default=6_000_000, help="steps (default: 6,000,000)")
    parser.add_argument("--out", help="run folder (default: runs/general-<variant>-seed<seed>)")
    args = parser.parse_args()
    cfg = dataclasses.replace(PPOConfig(), **VARIANTS[args.variant])
    train.config_for = lambda algo: cfg  # train.py builds the model and records its settings from this
    out = args.out or f"runs/general-{args.variant}-seed{args.seed}"
    return train.main([*GENERALIST_FLAGS, "--seed", str(args.seed), "--total-timesteps", str(args.total_timesteps),
                       "--out", out])


if __name__ == "__main__":
    sys.exit(main())
