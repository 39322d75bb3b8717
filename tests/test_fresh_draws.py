"""scripts/fresh_draws.py end to end on two draws: BCD solves them here and every policy gets its row."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_fresh_draws_grades_each_policy_against_bcd_solved_here():
    cmd = [sys.executable, "scripts/fresh_draws.py", "models/ppo-general/seed0", "--n", "2", "--jobs", "1",
           "--seed", "3"]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert re.search(r"^2 fresh draws \(seed 3\); BCD feasible on 2, .* \(2 solved in this run", res.stdout, re.M), \
        res.stdout
    rows = {m[0]: m for m in re.findall(r"^\| (\S+) \| (\d+)/(\d+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \[([\d.]+), "
                                         r"([\d.]+)\] \|$", res.stdout, re.M)}
    assert set(rows) == {"models/ppo-general/seed0", "tour", "tour-climb"}, res.stdout
    for name, feasible, graded, mean, worst, score, low, high in rows.values():
        assert graded == "2" and 0 < float(worst) <= float(mean)  # (an agent may beat a local optimum: no cap)
        assert float(low) <= float(score) <= float(high)
    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)  # the same draws: cached
    assert again.returncode == 0 and "(0 solved in this run" in again.stdout, again.stdout + again.stderr[-2000:]
    assert again.stdout.split("\n")[2:] == res.stdout.split("\n")[2:]  # the same table
    bad = subprocess.run([sys.executable, "scripts/fresh_draws.py", "models/ppo-general", "--n", "1"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--n must be >= 2" in bad.stderr
