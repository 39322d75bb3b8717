"""Where the fair tour loses to BCD on val-wide (issue #24): its powers and schedule, or its trajectories?

For each scenario: the fair tour's plan; the same tracks with BCD's power and schedule blocks (P2.2b, P2.1)
iterated from it (only where the tour is feasible); BCD's tracks with the heuristic's schedule and powers
(nearest GD, IT-safe P_ave, then rmin_schedule); BCD. Prints per scenario its id, K, Gamma (dB) and the three % of
BCD (None: infeasible), then the means.
"""
import dataclasses
import json
import sys
import numpy as np
from uav_secure_env import score_plan, Plan
from uav_secure_env.policies import tour_plan, it_safe_powers, nearest_gd_schedule, rmin_schedule
from uav_secure_env.suites import load_suite
from solvers.power import PowerSubproblem
from solvers.schedule import ScheduleSubproblem
from solvers.convex import solve_problem

suite = load_suite(sys.argv[1] if len(sys.argv) > 1 else "val-wide")
rows = []
for e in suite.entries:
    s = suite.scenarios[e.id]
    bcd = json.loads(suite.bcd_result_path(e.id).read_text())
    if "plan" not in bcd:
        continue
    bplan = Plan.from_dict(bcd["plan"])
    ref = bcd["asse"]
    tour = tour_plan(s, climb=True, fair=True)
    st = score_plan(s, tour)
    opt = None
    if st.feasible:
        plan, best = tour, st.asse
        ps, ss = PowerSubproblem(s), ScheduleSubproblem(s)
        for it in range(6):
            for sub in (ps, ss):
                sub.set_point(plan)
                try:
                    solve_problem("sub", sub.problem)
                except Exception:  # a subproblem no solver answered: that block is skipped this round
                    continue
                if sub is ps:
                    p_gd, p_j = sub.powers()
                    cand = dataclasses.replace(plan, p_gd=np.where(plan.schedule >= 0, p_gd, 0.0), p_j=p_j)
                else:
                    sched = sub.schedule()
                    cand = dataclasses.replace(plan, schedule=sched, p_gd=sub.powers(sched))
                sc = score_plan(s, cand)
                if sc.feasible and sc.asse >= best:
                    plan, best = cand, sc.asse
        opt = best
    sched = rmin_schedule(s, bplan.u, bplan.j, nearest_gd_schedule(s, bplan.u))
    pg, pj = it_safe_powers(s, bplan.j, sched, min(s.p_gd_avg_w, s.p_gd_max_w), min(s.p_j_avg_w, s.p_j_max_w))
    sh = score_plan(s, Plan(u=bplan.u, j=bplan.j, p_gd=pg, p_j=pj, schedule=sched))
    heur = sh.asse if sh.feasible else None
    r = lambda x: None if x is None else 100 * x / ref
    gamma_db = round(10 * np.log10(s.gamma_w), 1)
    rows.append((e.id, s.n_gds, gamma_db, r(st.asse) if st.feasible else None, r(opt), r(heur)))
    print(*rows[-1], flush=True)
for i, name in ((3, "tour-fair"), (4, "tour-fair + P2.2b/P2.1"), (5, "BCD tracks + heuristic powers")):
    v = [x[i] for x in rows if x[i] is not None]
    print(f"{name}: feasible {len(v)}/{len(rows)}, mean {np.mean(v):.1f} %")
both = [x for x in rows if x[3] is not None and x[4] is not None]
print(f"on the {len(both)} where the tour is feasible: tour {np.mean([x[3] for x in both]):.1f}, +powers/schedule "
      f"{np.mean([x[4] for x in both]):.1f}")
