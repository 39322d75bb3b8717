"""Superseded by ``python train.py --seeds S [S ...]`` (:mod:`agents.seeds`), which this only calls.

Run: ``python scripts/seed_table.py [--seeds 0 1 2 3 4] [--out runs/seeds] [--force] [-- TRAIN FLAGS]``
is ``python train.py --seeds 0 1 2 3 4 --out runs/seeds [--force] TRAIN FLAGS``; kept so that the
commands recorded in earlier results still run. It writes ``OUT/seeds.md``, ``OUT/seeds.json`` and
``OUT/learning_curves.png`` (the tables shipped as ``models/ppo/seed_table.{md,json}`` came from this
script before it moved into train.py; the runs are read, not retrained, from the same folders).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import train  # noqa: E402
from uav_secure_env.cli import run_cli  # noqa: E402


def main() -> int:
    argv = sys.argv[1:]
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4], help="seeds (default: 0 1 2 3 4)")
    parser.add_argument("--out", default="runs/seeds", help="folder of the runs and the table (default: runs/seeds)")
    parser.add_argument("--force", action="store_true", help="retrain seeds that already have a summary.json")
    args = parser.parse_args(argv[: argv.index("--")] if "--" in argv else argv)
    return train.main(["--seeds", *map(str, args.seeds), "--out", args.out, *(["--force"] if args.force else []),
                       *extra])


if __name__ == "__main__":
    run_cli(main)
