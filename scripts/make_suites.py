"""Write the shipped suites' scenario files (``uav_secure_env/suites/<name>/``), then solve them with BCD.

Run: ``python scripts/make_suites.py [--test 64] [--val 16] [--test-wide 161] [--val-wide 35]``, then, for each suite,
``python -m solvers suite NAME --out uav_secure_env/suites/NAME/bcd --jobs 2``.

* ``paper``: the default scenario and the sensitivity cases the paper quotes an ASSE for.
* ``test`` and ``val``: the first draws of their held-out streams (:func:`uav_secure_env.suites.draw_suite_scenarios`).
* ``test-wide`` and ``val-wide``: the same from ``ScenarioRandomizer.wide()``, stratified by K (23 and 5 per K from 2
  to 8: issue #24 asks for at least 160 and 20 per K, and at least 32).

Changing a suite's scenarios is a new version of it: bump ``VERSION`` and re-solve.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uav_secure_env import Scenario  # noqa: E402
from uav_secure_env.randomizer import WIDE  # noqa: E402
from uav_secure_env.suites import (SUITE_ENTROPY, SUITE_STREAMS, SUITES_DIR, draw_suite_scenarios,  # noqa: E402
                                   suite_randomizer, write_suite_files)

VERSION = 1
#: The randomizer's fields that only the wide distribution uses (left out of a narrow suite's index).
WIDE_ONLY = (*WIDE, "budget_floor_margin")

#: (id, Scenario.replace changes, the paper's ASSE, where the paper quotes it)
PAPER_CASES = (
    ("default", {}, 6.252, "Fig. 2b (Table III: U 175/65 W, Gamma -105 dB, T 40 s)"),
    ("u_ver_25w", {"u_ver_budget_w": 25.0}, 6.161, "Fig. 2b"),
    ("u_hor_145w", {"u_hor_budget_w": 145.0}, 5.762, "Fig. 2b"),
    ("gamma_m115db", {"gamma_db": -115.0}, 5.923, "Fig. 2c"),
    ("gamma_m95db", {"gamma_db": -95.0}, 6.348, "Fig. 2c"),
)

DESCRIPTIONS = {
    "paper": "The paper's default scenario (Table III) and the sensitivity cases it quotes an ASSE for.",
    "test": "Held-out draws of ScenarioRandomizer() from Scenario.paper_default(): the benchmark's test set. "
            "No training run may use them.",
    "val": "Draws of ScenarioRandomizer() for model selection during training (disjoint from test).",
    "test-wide": "Held-out draws of ScenarioRandomizer.wide() (K from 2 to 8, Gamma, budgets, T, powers, R_min, r_E) "
                 "from Scenario.paper_default(), stratified by K: the wide benchmark's test set. No training run may "
                 "use them.",
    "val-wide": "Draws of ScenarioRandomizer.wide() for model selection during training, stratified by K (disjoint "
                "from test-wide).",
}


def write_suite(name: str, entries: list[tuple[str, Scenario, dict]], extra: dict) -> None:
    folder = SUITES_DIR / name
    (folder / "scenarios").mkdir(parents=True, exist_ok=True)
    for stale in (folder / "scenarios").glob("*.json"):
        if stale.stem not in {sid for sid, _, _ in entries}:
            stale.unlink()
    write_suite_files(folder, name, VERSION, DESCRIPTIONS[name], entries, extra)
    print(f"{name}: {len(entries)} scenarios -> {folder}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--test", type=int, default=64, help="draws in the test suite (default: 64)")
    parser.add_argument("--val", type=int, default=16, help="draws in the validation suite (default: 16)")
    parser.add_argument("--test-wide", type=int, default=161, help="draws in the wide test suite (default: 161)")
    parser.add_argument("--val-wide", type=int, default=35, help="draws in the wide validation suite (default: 35)")
    parser.add_argument("--only", nargs="+", choices=sorted(DESCRIPTIONS), metavar="SUITE",
                        help=f"write only these suites (default: all of {', '.join(sorted(DESCRIPTIONS))})")
    args = parser.parse_args()
    only = set(args.only or DESCRIPTIONS)
    base = Scenario.paper_default()
    if "paper" in only:
        write_suite("paper", [(sid, base.replace(**changes), {"paper_asse": paper, "paper_source": where})
                              for sid, changes, paper, where in PAPER_CASES], {})
    for name, n in (("test", args.test), ("val", args.val), ("test-wide", args.test_wide),
                    ("val-wide", args.val_wide)):
        if name not in only:
            continue
        randomizer = suite_randomizer(name)
        draws = draw_suite_scenarios(name, n, randomizer, base)
        info = [{"draw": i, "k": s.n_gds} if randomizer.is_wide else {"draw": i} for i, s in enumerate(draws)]
        write_suite(name, [(f"{name.replace('-', '_')}_{i:03d}", s, x) for i, (s, x) in enumerate(zip(draws, info))],
                    {"randomizer": {k: v for k, v in vars(randomizer).items()
                                    if k != "exclude" and (randomizer.is_wide or k not in WIDE_ONLY)},
                     "seeds": f"np.random.SeedSequence({SUITE_ENTROPY:#x}, spawn_key=({SUITE_STREAMS[name]}, i))"})


if __name__ == "__main__":
    main()
