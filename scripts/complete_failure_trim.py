"""Which complete failures of a case2_complete Monte Carlo can be trimmed at all, under the
paper's wind-moment law (eq. 2), and how many of each kind were held.

For every faulty trial: the mean wind's moment on a level, hovering vehicle (eq. 2:
tau = C_moment * v_wind, NED components on body axes, whatever the heading; with
--with-gust the wind at the failure instant, the mean wind plus the 1-cosine gust's value
then, turbulence left out), and whether
the five remaining motors can make thrust m g and the counter-torque (bounded least
squares on the true airframe's allocation)

* with yaw balanced (zero yaw torque): a trim the vehicle can hold;
* only with yaw given up: the plant has no yaw damping, so the vehicle spins up;
* not at all.

Then the number of trials of each kind whose altitude stayed within --tolerance of the
reference after the failure (``max_alt_dev_after_fault_m`` of the per-trial CSV).

Usage (after the Monte Carlo wrote out/case2/trials.csv):
  .venv/bin/pifdi-montecarlo --scenario case2_complete --params config/presets/robust.yaml \\
      --set controller.reconfigure_on_failure=true --seed 5
  .venv/bin/python scripts/complete_failure_trim.py --seed 5 out/case2/trials.csv [--with-gust]
"""
from __future__ import annotations

import argparse
import csv
import sys

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("csv", help="per-trial CSV of the case2_complete Monte Carlo (out/case2/trials.csv)")
    ap.add_argument("--seed", type=int, default=5, help="the Monte Carlo's --seed (default 5)")
    ap.add_argument("--scenario", default="case2_complete", help="Monte Carlo scenario (default case2_complete)")
    ap.add_argument("--params", action="append", default=[], metavar="FILE",
                    help="params files of the run (default config/presets/robust.yaml)")
    ap.add_argument("--tolerance", type=float, default=1.0, help="altitude band counted as held [m] (default 1)")
    ap.add_argument("--with-gust", action="store_true",
                    help="the wind at the failure instant (mean + the gust's value then) instead of the mean wind")
    a = ap.parse_args(argv)
    from scipy.optimize import lsq_linear
    from pifdi_sim.plant.truth import truth_airframe
    from pifdi_estimators.wind_moment import wind_moment
    from pifdi_sim.experiments.montecarlo.draw import McScenario, make_trials
    from pifdi_sim.plant.simulation import merged_params
    from pifdi_sim.plant.wind.gust import gust_direction_ned

    params = merged_params(a.params or ["config/presets/robust.yaml"])
    if params.get("truth.wind_moment_law", "paper_eq2") != "paper_eq2":
        sys.exit("this analysis is for the paper's law (truth.wind_moment_law: paper_eq2)")
    mc = McScenario.load(a.scenario)
    af = truth_airframe(params)
    trials = make_trials(mc, a.seed, mc.n_trials, True, af.n_motors)
    with open(a.csv) as f:
        rows = [r for r in csv.DictReader(f) if float(r["fault_motor"]) > 0]
    if len(rows) != len(trials) or any(int(float(r["seed"])) != t.seed for r, t in zip(rows, trials)):
        sys.exit(f"{a.csv} is not the faulty trials of {a.scenario} with seed {a.seed}")
    A, T = af.allocation, af.mass_kg * af.gravity_m_s2
    kinds = {"yaw-balanced trim": [], "only with yaw given up": [], "no trim at all": []}
    for tr, r in zip(trials, rows):
        v = tr.mean_speed_m_s * np.array([np.cos(tr.mean_dir_rad), np.sin(tr.mean_dir_rad), 0.0])
        if a.with_gust:      # 1-cosine gust (eq. 8) at the failure time
            for g in tr.gusts:
                x = (tr.fault["t_start_s"] - g.t_start_s) / g.duration_s
                if 0.0 <= x <= 1.0:
                    v = v + 0.5 * g.magnitude_m_s * (1 - np.cos(2 * np.pi * x)) * \
                        gust_direction_ned(g.azimuth_rad, g.elevation_rad).reshape(3)
        tau = wind_moment("paper_eq2", af.c_moment_n_s, v[None])[0]
        keep = np.ones(af.n_motors, bool)
        keep[int(float(r["fault_motor"])) - 1] = False
        want = np.array([T, -tau[0], -tau[1], 0.0])

        def reachable(n_rows):
            res = lsq_linear(A[:n_rows, keep], want[:n_rows], bounds=(af.f_min_n, af.f_max_n), method="bvls")
            return np.linalg.norm(A[:n_rows, keep] @ res.x - want[:n_rows]) < 1e-6
        held = float(r["max_alt_dev_after_fault_m"]) <= a.tolerance
        kind = "yaw-balanced trim" if reachable(4) else ("only with yaw given up" if reachable(3) else "no trim at all")
        kinds[kind].append(held)
    print(f"{a.scenario}, seed {a.seed}: {len(rows)} complete failures, mean wind "
          f"{min(t.mean_speed_m_s for t in trials):.1f}-{max(t.mean_speed_m_s for t in trials):.1f} m/s"
          + (", wind at the failure instant (mean + gust)" if a.with_gust else ""))
    for k, v in kinds.items():
        print(f"  {k:24s}: {len(v):3d} trials, {sum(v):3d} held within {a.tolerance:g} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
