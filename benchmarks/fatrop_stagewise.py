"""fatrop on the paper's NLMPC problem in stage-wise form: closed-loop solve times and IPOPT equivalence.

Run: python benchmarks/fatrop_stagewise.py [--repeats N] [--json FILE]

fatrop (an interior-point solver with a Riccati-based linear solver, shipped in CasADi) needs an
optimal control problem in stage-wise form, which the controller's NLP (nlmpc_mj/controllers/nlp.py)
is not: there the inputs after m are shared across stages and du couples neighbouring stages. Here the
same criterion (5) is written stage by stage:
- the state is augmented with the previous input, s = [x, y, th, u(k-1)], so du is stage-local;
- variables are ordered s0 u0 s1 u1 ... s_p; each stage's gap-closing constraint s(k+1) - F(s, u) = 0
  comes first, then its path constraints (the initial state at stage 0, the input bounds, and
  u(k) - u(k-1) = 0 for k >= m, which holds the inputs after m).
The closed loop runs on the exact unicycle with a zero-order hold (the ideal plant at the samples),
warm-started from the shifted solution, and is compared with IPOPT's closed loop of the same
experiment. The controller's default solver is measured by benchmarks/solve_time.py.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import casadi as ca
import numpy as np

from nlmpc_mj import load_config, run_experiment
from nlmpc_mj.controllers.dynamics import step_function
from nlmpc_mj.references import make_reference

PAPER = Path(__file__).resolve().parent.parent / "experiments" / "paper"
EXPERIMENTS = ["fig07_exponential", "fig11_tracking_exponential"]
NS, NU = 5, 2


def stagewise_solver(cfg) -> tuple[ca.Function, np.ndarray, np.ndarray]:
    """fatrop for criterion (5) in stage-wise form; returns the solver and the bounds on g."""
    p, m = cfg.prediction_horizon, cfg.m
    step = step_function(cfg.discretisation, cfg.dt, cfg.rk4_substeps)
    S = [ca.SX.sym(f"s{k}", NS) for k in range(p + 1)]
    U = [ca.SX.sym(f"u{k}", NU) for k in range(p)]
    s0, refs = ca.SX.sym("s0", NS), ca.SX.sym("r", 3, p)
    Q, P, R, Om = (np.array(M) for M in (cfg.Q, cfg.P, cfg.R, cfg.terminal_weight))
    w, g, lbg, ubg, equality, cost = [], [], [], [], [], 0
    lo, hi = list(cfg.input_lower), list(cfg.input_upper)

    def constrain(expr, low, high, eq):
        g.append(expr)
        lbg.extend(low)
        ubg.extend(high)
        equality.extend([eq] * len(low))

    for k in range(p):
        w += [S[k], U[k]]
        constrain(S[k + 1] - ca.vertcat(step(S[k][:3], U[k]), U[k]), [0.0] * NS, [0.0] * NS, True)
        if k == 0:
            constrain(S[0] - s0, [0.0] * NS, [0.0] * NS, True)
        if k >= m:
            constrain(U[k] - S[k][3:], [0.0] * NU, [0.0] * NU, True)
        else:
            constrain(U[k], lo, hi, False)
            du = U[k] - S[k][3:]
            cost += ca.bilin(P, U[k]) + ca.bilin(R, du)
        cost += cfg.weight_growth**k * ca.bilin(Q, S[k + 1][:3] - refs[:, k])
    w.append(S[p])
    cost += ca.bilin(Om, S[p][:3] - refs[:, p - 1])
    nlp = {"x": ca.vertcat(*w), "p": ca.vertcat(s0, ca.vec(refs)), "f": cost, "g": ca.vertcat(*g)}
    opts = {
        "structure_detection": "auto",
        "equality": equality,
        "expand": True,
        "print_time": False,
        "error_on_fail": False,
        "fatrop": {"print_level": 0, "max_iter": cfg.max_iter},
    }
    return ca.nlpsol("fatrop_stagewise", "fatrop", nlp, opts), np.array(lbg), np.array(ubg)


def closed_loop(stem: str) -> dict[str, object]:
    exp = load_config(PAPER / f"{stem}.toml")
    cfg = exp.controller
    p, step = cfg.prediction_horizon, step_function(cfg.discretisation, cfg.dt, cfg.rk4_substeps)
    reference = make_reference(exp.reference, exp.duration + p * cfg.dt + 1.0)
    start = time.perf_counter()
    solver, lbg, ubg = stagewise_solver(cfg)
    build = time.perf_counter() - start
    x, u_prev = np.array(exp.initial_state, dtype=float), np.array(exp.initial_input, dtype=float)
    s = [np.concatenate([x, u_prev])]
    for _ in range(p):  # cold start: the initial input held, rolled out
        s.append(np.concatenate([np.asarray(step(s[-1][:3], u_prev)).ravel(), u_prev]))
    guess = np.concatenate([np.concatenate([s[k], u_prev]) for k in range(p)] + [s[p]])
    times, iterations, failures, samples = [], [], 0, [x.copy()]
    steps = np.arange(1, p + 1) * cfg.dt
    for k in range(round(exp.duration / cfg.dt)):
        t = k * cfg.dt
        params = np.concatenate([x, u_prev, np.asarray(reference.state(t + steps)).ravel()])
        tic = time.perf_counter()
        sol = solver(x0=guess, p=params, lbg=lbg, ubg=ubg)
        times.append(time.perf_counter() - tic)
        stats = solver.stats()
        iterations.append(int(stats.get("iter_count", 0)))
        failures += not stats.get("success", False)
        z = np.asarray(sol["x"]).ravel()
        blocks = [z[j * (NS + NU) : (j + 1) * (NS + NU)] for j in range(p)] + [z[p * (NS + NU) :]]
        u = blocks[0][NS:]
        guess = np.concatenate([*blocks[1:-1], np.concatenate([blocks[-1], blocks[-2][NS:]]), blocks[-1]])
        x, u_prev = np.asarray(step(x, u)).ravel(), u
        samples.append(x.copy())
    ipopt = run_experiment(load_config(PAPER / f"{stem}.toml", ['controller.solver="ipopt"']))
    at_samples = np.array([*ipopt.control.pose, ipopt.poses[-1]])
    t_ms = 1e3 * np.array(times)
    return {
        "experiment": stem,
        "build_ms": 1e3 * build,
        "median_ms": float(np.median(t_ms[1:])),
        "p99_ms": float(np.percentile(t_ms[1:], 99)),
        "first_solve_ms": float(t_ms[0]),
        "median_iterations": float(np.median(iterations[1:])),
        "first_iterations": iterations[0],
        "failures": failures,
        "max_state_diff_vs_ipopt": float(np.max(np.abs(np.array(samples) - at_samples))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="closed loops per experiment (medians)")
    parser.add_argument("--json", type=Path, help="also write the rows as JSON")
    args = parser.parse_args()
    rows = []
    for stem in EXPERIMENTS:
        runs = [closed_loop(stem) for _ in range(args.repeats)]
        row = {k: (float(np.median([r[k] for r in runs])) if isinstance(v, float) else v) for k, v in runs[0].items()}
        rows.append(row)
        print(
            f"{stem:28s} build {row['build_ms']:6.1f} ms  median {row['median_ms']:.3f} ms  p99 {row['p99_ms']:.3f} ms"
            f"  first {row['first_solve_ms']:.3f} ms  iterations {row['median_iterations']:.0f} (first"
            f" {row['first_iterations']})  failures {row['failures']}  dx ipopt {row['max_state_diff_vs_ipopt']:.1e}",
            flush=True,
        )
    if args.json:
        args.json.write_text(json.dumps({"rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
