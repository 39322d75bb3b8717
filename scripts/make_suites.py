"""Write the shipped suites' scenario files (``uav_secure_env/suites/<name>/``), then solve them with BCD.

Run: ``python scripts/make_suites.py [--test 64] [--val 16]``, then, for each suite,
``python -m solvers suite NAME --out uav_secure_env/suites/NAME/bcd --jobs 2``.

* ``paper``: the default scenario and the sensitivity cases the paper quotes an ASSE for.
* ``test`` and ``val``: the first draws of their held-out streams (:func:`uav_secure_env.suites.draw_suite_scenarios`).

Changing a suite's scenarios is a new version of it: bump ``VERSION`` and re-solve.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uav_secure_env import Scenario, ScenarioRandomizer  # noqa: E402
from uav_secure_env.suites import (SUITE_ENTROPY, SUITE_STREAMS, SUITES_DIR, draw_suite_scenarios,  # noqa: E402
                                   write_suite_files)

VERSION = 1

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
    args = parser.parse_args()
    base = Scenario.paper_default()
    write_suite("paper", [(sid, base.replace(**changes), {"paper_asse": paper, "paper_source": where})
                          for sid, changes, paper, where in PAPER_CASES], {})
    randomizer = ScenarioRandomizer()
    for name, n in (("test", args.test), ("val", args.val)):
        draws = draw_suite_scenarios(name, n, randomizer, base)
        write_suite(name, [(f"{name}_{i:03d}", s, {"draw": i}) for i, s in enumerate(draws)],
                    {"randomizer": {k: v for k, v in vars(randomizer).items() if k != "exclude"},
                     "seeds": f"np.random.SeedSequence({SUITE_ENTROPY:#x}, spawn_key=({SUITE_STREAMS[name]}, i))"})


if __name__ == "__main__":
    main()
