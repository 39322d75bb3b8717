"""``scripts/reproduce_paper.py --quick`` end to end: every figure, the paper-numbers table and results.json."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).parents[1]

FIGURES = (
    "fig2a_convergence_schemes.png",
    "fig2b_convergence_u_budget.png",
    "fig2c_convergence_gamma.png",
    "fig2d_convergence_duration.png",
    "fig3_trajectories_schemes.png",
    "fig4_power_sse.png",
    "fig5_u_budget_trajectories.png",
    "fig6_jammer_gamma.png",
    "fig7a_asse_vs_duration.png",
    "fig7b_asse_vs_u_hor_budget.png",
    "fig7c_asse_vs_r_e.png",
    "fig7d_asse_vs_gamma.png",
)
PAPER_NUMBERS = ("6.252", "6.161", "5.762", "5.923", "6.247", "6.348")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_quick_mode_writes_every_figure_and_the_table(tmp_path: Path) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "scripts/reproduce_paper.py", "--quick", "--out", str(tmp_path),
                           "--jobs", "1", "--no-cache"], check=False, cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, f"stdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}"

    table = (tmp_path / "paper_numbers.md").read_text()
    for number in PAPER_NUMBERS:
        assert number in table, f"paper number {number} missing from paper_numbers.md"
    assert "| case | paper" in table and "ratio ours/paper" in table
    # T = 30 s is impossible (J's 130 W horizontal budget): skipped and reported, not a crash
    assert "infeasible scenario: scenario.j_hor_budget_w" in table
    assert not list(tmp_path.glob(".*.tmp")), "a temporary file was left behind"

    results = json.loads((tmp_path / "results.json").read_text())
    assert sorted(results["meta"]["figures"]) == sorted(FIGURES)
    assert {row["paper"] for row in results["paper_numbers"]} == {float(n) for n in PAPER_NUMBERS}
    default = results["paper_numbers"][0]
    assert default["status"] == "ok" and default["feasible"] and 0 < default["ours"] < 20
    fig2a = results["figures"]["fig2a_convergence_schemes"]
    assert {s["scheme"] for s in fig2a["series"]} == {"proposed", "fuoj", "ujnp", "uj2d"}
    for series in fig2a["series"]:  # the BCD steps are monotone in the true ASSE
        assert all(b >= a - 1e-9 for a, b in zip(series["y"], series["y"][1:]))

    for name in FIGURES:
        path = tmp_path / name
        assert path.is_file(), f"{name} was not written"
        data = path.read_bytes()
        assert len(data) > 1000 and data.startswith(PNG_MAGIC), f"{name} is not a non-empty PNG"
