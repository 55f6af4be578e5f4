"""What the ``cbf`` shield costs: its kernel step against the ``tank`` shield's, and one QP call.

    python bench/cbf_cost.py                           # N = 12 and 50, 7 alternating repeats
    python bench/cbf_cost.py --sizes 12 50 --repeats 9 --steps 200
    python bench/cbf_cost.py --qp                      # also one QP: the numba routine vs libraries

Kernel step: ``lagav_env.shield(parallel_env("circle", N=N), mode)`` driven by the ``naive``
policy (the circle swap: every agent crosses the crowded centre), ``steps`` environment steps of
10 kernel steps each from ``reset(seed=repeat)``. Timed per environment step: the kernel call
(``env._advance``, i.e. :func:`lagav_env.sim.advance` over the 10 kernel steps, divided by 10 to
give a kernel step) and the whole ``env.step`` (observations, rewards, infos too). The policy's
own cost is outside both. Repeats alternate over the rows (repeat 1 of every row, then repeat
2, ...), so that a slow spell of the shared machine falls on every row alike; the table gives
medians over repeats and the ratio of medians cbf / tank. Numbers depend on the machine; the
ratio much less. Nothing is asserted.

``--qp``: one QP of the filter, ``min ||x - y||^2 s.t. G x <= c, ||x|| <= 1`` in 2-D with ``K``
rows (random instances, ``y`` outside the ball; the share with the ball active and the mean
number of active rows are printed): the in-kernel
routine :func:`lagav_env.control.cbf.project_ball_halfspaces` (timed inside numba, over many
instances) against whichever QP libraries are importable, each called from Python once per
instance as a per-agent filter would be: ``quadprog`` and ``osqp`` (the ball replaced by a
circumscribed 32-gon: they take linear constraints only), ``clarabel`` (the exact second-order
cone) and ``scipy.optimize.minimize(method="SLSQP")`` (exact). Each library's answer is
compared with the routine's (the largest ``|x - x_ref|``). The libraries are not dependencies of
``lagav_env``; install them into a scratch environment to measure them.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np


def kernel_rows(sizes: list[int], repeats: int, steps: int, policy_name: str) -> list[dict]:
    import lagav_env
    from lagav_env.baselines import make_policy

    modes = ("tank", "cbf")
    envs = {}
    for N in sizes:
        for mode in modes:
            env = lagav_env.shield(lagav_env.parallel_env("circle", N=N, max_cycles=10**6), mode)
            inner = env.unwrapped
            clock = {"kernel": 0.0}
            advance = inner._advance

            def timed(cfg, _advance=advance, _clock=clock, **inputs):
                start = time.perf_counter()
                _advance(cfg, **inputs)
                _clock["kernel"] += time.perf_counter() - start

            inner._advance = timed  # the instance's own attribute: times the kernel call only
            envs[N, mode] = (env, clock)
            obs, _ = env.reset(seed=0)  # warm-up: numba compiles or loads its cache
            policy = make_policy(policy_name, env, seed=0)
            for _ in range(3):
                obs, *_ = env.step(policy(obs))
    samples: dict[tuple[int, str], dict[str, list[float]]] = {
        key: {"kernel": [], "step": [], "infeasible": []} for key in envs
    }
    for repeat in range(repeats):
        for key, (env, clock) in envs.items():
            obs, _ = env.reset(seed=repeat)
            policy = make_policy(policy_name, env, seed=repeat)
            clock["kernel"] = 0.0
            stepping = 0.0
            infeasible = 0
            for _ in range(steps):
                actions = policy(obs)
                start = time.perf_counter()
                obs, _, _, _, infos = env.step(actions)
                stepping += time.perf_counter() - start
                infeasible += sum(i.get("cbf_infeasible", 0) for i in infos.values())
                if not env.agents:
                    obs, _ = env.reset(seed=repeat)
            substeps = env.unwrapped.substeps
            samples[key]["kernel"].append(clock["kernel"] / (steps * substeps))
            samples[key]["step"].append(stepping / steps)
            samples[key]["infeasible"].append(infeasible / (steps * substeps * env.unwrapped.N))
    rows = []
    for N in sizes:
        med = {mode: {k: statistics.median(v) for k, v in samples[N, mode].items()} for mode in modes}
        for mode in modes:
            kernel = samples[N, mode]["kernel"]
            rows.append(
                {
                    "N": N,
                    "mode": mode,
                    "kernel_us": 1e6 * med[mode]["kernel"],
                    "kernel_spread": [1e6 * min(kernel), 1e6 * max(kernel)],
                    "step_ms": 1e3 * med[mode]["step"],
                    "infeasible": med[mode]["infeasible"],
                    "ratio": med[mode]["kernel"] / med["tank"]["kernel"],
                    "step_ratio": med[mode]["step"] / med["tank"]["step"],
                }
            )
    return rows


def kernel_table(rows: list[dict]) -> str:
    lines = [
        "| N | shield | kernel step (us), median [min, max] | ratio to tank | env step (ms) | ratio to tank "
        "| infeasible QPs per agent-kernel-step |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lo, hi = r["kernel_spread"]
        lines.append(
            f"| {r['N']} | {r['mode']} | {r['kernel_us']:.1f} [{lo:.1f}, {hi:.1f}] | {r['ratio']:.2f} "
            f"| {r['step_ms']:.3f} | {r['step_ratio']:.2f} | "
            + (f"{r['infeasible']:.3g} |" if r["mode"] == "cbf" else "— |")
        )
    return "\n".join(lines)


# -- one QP --------------------------------------------------------------------------------------


def qp_instances(count: int, rows: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """2-D instances: ``rows`` unit rows facing +x that cut through the ball, ``y`` outside the ball
    toward its upper right, so that the ball and one or two rows are typically active."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        angles = rng.uniform(-1.2, 1.2, rows)
        G = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        c = rng.uniform(0.1, 0.6, rows)
        phi = rng.uniform(0.6, 1.6)
        out.append((3.0 * np.array([np.cos(phi), np.sin(phi)]), G, c))
    return out


def time_calls(solve: Callable, instances: list, repeat: int) -> tuple[float, list[np.ndarray]]:
    answers = [solve(*inst) for inst in instances]  # warm-up, and the answers to compare
    times = []
    for _ in range(repeat):
        for inst in instances:
            start = time.perf_counter()
            solve(*inst)
            times.append(time.perf_counter() - start)
    return statistics.median(times), answers


def library_solvers() -> dict[str, Callable]:
    """The QP libraries that import here, each as ``solve(y, G, c) -> x``."""
    solvers: dict[str, Callable] = {}
    theta = np.linspace(0.0, 2 * np.pi, 32, endpoint=False)
    # the circumscribed 32-gon: its rows (cos, sin) . x <= 1 / cos(pi/32) contain the ball
    polygon = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    bound = np.full(32, 1.0 / np.cos(np.pi / 32))
    try:
        import quadprog

        def quadprog_solve(y, G, c):
            A = np.vstack([G, polygon])
            b = np.concatenate([c, bound])
            return quadprog.solve_qp(2.0 * np.eye(2), 2.0 * y, -A.T, -b)[0]

        solvers["quadprog (32-gon)"] = quadprog_solve
    except ImportError:
        pass
    try:
        import osqp
        from scipy import sparse

        def osqp_solve(y, G, c):
            A = sparse.csc_matrix(np.vstack([G, polygon]))
            b = np.concatenate([c, bound])
            problem = osqp.OSQP()
            problem.setup(
                sparse.csc_matrix(2.0 * np.eye(2)), -2.0 * y, A, -np.inf * np.ones_like(b), b,
                verbose=False, eps_abs=1e-9, eps_rel=1e-9, polish=True,
            )  # fmt: skip
            return problem.solve().x

        solvers["osqp (32-gon)"] = osqp_solve
    except ImportError:
        pass
    try:
        import clarabel
        from scipy import sparse

        def clarabel_solve(y, G, c):
            k = G.shape[0]
            # s = b - A x in (nonnegative orthant)^k x (second-order cone of [1; x])
            A = sparse.csc_matrix(np.vstack([G, np.zeros((1, 2)), -np.eye(2)]))
            b = np.concatenate([c, [1.0, 0.0, 0.0]])
            settings = clarabel.DefaultSettings()
            settings.verbose = False
            cones = [clarabel.NonnegativeConeT(k), clarabel.SecondOrderConeT(3)]
            P = sparse.csc_matrix(2.0 * np.eye(2))
            solver = clarabel.DefaultSolver(P, -2.0 * y, A, b, cones, settings)
            return np.array(solver.solve().x)

        solvers["clarabel (exact cone)"] = clarabel_solve
    except ImportError:
        pass
    try:
        from scipy.optimize import minimize

        def slsqp_solve(y, G, c):
            cons = [
                {"type": "ineq", "fun": lambda z: c - G @ z, "jac": lambda z: -G},
                {"type": "ineq", "fun": lambda z: 1.0 - z @ z, "jac": lambda z: -2.0 * z},
            ]
            return minimize(
                lambda z: np.sum((z - y) ** 2), np.zeros(2), jac=lambda z: 2 * (z - y), constraints=cons,
                method="SLSQP", options={"ftol": 1e-12},
            ).x  # fmt: skip

        solvers["scipy SLSQP (exact)"] = slsqp_solve
    except ImportError:
        pass
    return solvers


def qp_rows(rows: int, count: int) -> list[dict]:
    instances = qp_instances(count, rows)
    out = []
    reference = None
    try:
        from numba import njit

        from lagav_env.control.cbf import QP_TOL, project_ball_halfspaces, qp_scratch

        @njit
        def loop(Y, Gs, Cs, X, repeat):
            keep, sub, work = qp_scratch(Gs.shape[1])
            for _ in range(repeat):
                for t in range(Y.shape[0]):
                    project_ball_halfspaces(Y[t], Gs[t], Cs[t], Gs.shape[1], X[t], keep, sub, work, QP_TOL)

        Y = np.array([i[0] for i in instances])
        Gs = np.array([i[1] for i in instances])
        Cs = np.array([i[2] for i in instances])
        X = np.empty_like(Y)
        loop(Y, Gs, Cs, X, 1)
        reference = X.copy()
        on_ball = np.mean(np.abs(np.linalg.norm(X, axis=1) - 1.0) < 1e-9)
        active = np.mean([np.sum(np.abs(G @ x - c) < 1e-9) for G, c, x in zip(Gs, Cs, X, strict=True)])
        print(f"(optimum on the ball in {on_ball:.0%} of the instances; {active:.2f} rows active on average)")
        repeat = 200
        start = time.perf_counter()
        loop(Y, Gs, Cs, X, repeat)
        per_call = (time.perf_counter() - start) / (repeat * len(instances))
        name = "lagav_env project_ball_halfspaces (numba, in-kernel)"
        out.append({"solver": name, "us": 1e6 * per_call, "err": 0.0})
    except ImportError as err:
        print(f"(lagav_env not importable here: {err}; the routine is not timed)")
    for name, solve in library_solvers().items():
        repeat = 1 if "SLSQP" in name else 5
        median, answers = time_calls(solve, instances, repeat)
        err = None if reference is None else float(np.max(np.abs(np.array(answers) - reference)))
        out.append({"solver": name, "us": 1e6 * median, "err": err})
    return out


def qp_table(rows: list[dict], K: int, count: int) -> str:
    lines = [
        f"One QP, 2-D, K = {K} rows, {count} instances:",
        "",
        "| solver | time per call (us, median) | largest difference to the routine's x |",
        "|---|---|---|",
    ]
    for r in rows:
        err = "—" if r["err"] is None else f"{r['err']:.2g}"
        lines.append(f"| {r['solver']} | {r['us']:.2f} | {err} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[12, 50])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--steps", type=int, default=100, help="environment steps per repeat")
    parser.add_argument("--policy", default="naive")
    parser.add_argument("--qp", action="store_true", help="also time one QP call (routine vs libraries)")
    parser.add_argument("--qp-only", action="store_true", help="only the QP comparison")
    parser.add_argument("--rows", type=int, default=6, help="K, constraint rows of the QP instances")
    parser.add_argument("--instances", type=int, default=400)
    args = parser.parse_args(argv)
    if not args.qp_only:
        rows = kernel_rows(args.sizes, args.repeats, args.steps, args.policy)
        print(
            f"circle, policy {args.policy}, {args.steps} env steps x 10 kernel steps per repeat, "
            f"{args.repeats} alternating repeats; medians\n"
        )
        print(kernel_table(rows))
    if args.qp or args.qp_only:
        print()
        print(qp_table(qp_rows(args.rows, args.instances), args.rows, args.instances))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
