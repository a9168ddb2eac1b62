"""Can the batched env match CartPole's vector env at N = 256 (issue #5's target)? A lower bound.

    python docs/experiments/cartpole_floor.py --json docs/results/cartpole_floor.json

Per 1 ms control period the plant takes at least 1 ms / substep RK4 steps (more where events
split a substep), each of 4 right-hand-side (RHS) evaluations. Measured in one run:

  target     CartPole-v1's native vector env at N: its time per sub-env step;
  work       our batched env at N under random actions: RK4 steps per sub-env step (S_RK4);
  substep    the trajectory error of larger substeps against the convergence test's reference
             and tolerances (tests/test_integrator.py): how few RK4 steps would still do;
  RHS        the plant's RHS over N plants: the shipped code (lg_env.plant.dynamics.derivatives,
             scalar, libm) and the most favourable rewrite found for a lockstep batched core:
             structure of arrays, branch-free (both cylinders always computed, then selected),
             polynomial exp/log/sin/cos, divisions by parameters precomputed as reciprocals,
             SIMD at numba's vector width and, in a subprocess, forced to 8 lanes (AVX-512).
             The rewrite is checked against the shipped RHS on random states before it is timed.

floor = (RK4 steps per sub-env step) x 4 x (fastest RHS): the time per sub-env step with the RHS
alone: no event search, no state commits, no task logic, no Python. It is a lower bound for any
implementation of this plant at this fidelity; divided by the cores it is the bound with
perfect multi-core scaling.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

REPO = Path(__file__).resolve().parents[2]


# --- polynomial elementary functions (vectorisable: no calls, no branches but selects) --------
@intrinsic
def _i64_as_f64(typingctx, a):
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.float64))
    return types.float64(types.int64), codegen


@intrinsic
def _f64_as_i64(typingctx, a):
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.int64))
    return types.int64(types.float64), codegen


LN2_HI, LN2_LO = 6.93147180369123816490e-01, 1.90821492927058770002e-10          # fdlibm
PIO2_HI, PIO2_LO = 1.57079632673412561417e+00, 6.07710050650619224932e-11        # fdlibm


@njit(inline="always", error_model="numpy")
def p_exp(x):
    """exp(x), |x| < 700: x = n ln2 + r, |r| <= ln2 / 2, Taylor to r^13, times 2^n."""
    n = np.floor(x * 1.4426950408889634 + 0.5)
    r = x - n * LN2_HI - n * LN2_LO
    p = 1.0 / 6227020800.0
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    return p * _i64_as_f64((np.int64(n) + 1023) << 52)


@njit(inline="always", error_model="numpy")
def p_log(x):
    """log(x), x > 0 normal: x = m 2^e, m in [sqrt(1/2), sqrt(2)), log m = 2 atanh(f)."""
    bits = _f64_as_i64(x)
    e = ((bits >> 52) & 0x7FF) - 1023
    m = _i64_as_f64((bits & 0x000FFFFFFFFFFFFF) | 0x3FF0000000000000)
    big = m > 1.4142135623730951
    m = m * 0.5 if big else m
    e = e + 1 if big else e
    f = (m - 1.0) / (m + 1.0)
    f2 = f * f
    p = 2.0 / 23.0
    p = p * f2 + 2.0 / 21.0
    p = p * f2 + 2.0 / 19.0
    p = p * f2 + 2.0 / 17.0
    p = p * f2 + 2.0 / 15.0
    p = p * f2 + 2.0 / 13.0
    p = p * f2 + 2.0 / 11.0
    p = p * f2 + 2.0 / 9.0
    p = p * f2 + 2.0 / 7.0
    p = p * f2 + 2.0 / 5.0
    p = p * f2 + 2.0 / 3.0
    p = p * f2 + 2.0
    return e * LN2_HI + (f * p + e * LN2_LO)


@njit(inline="always", error_model="numpy")
def _sin_kernel(r):      # |r| <= pi/4, Taylor to r^17
    r2 = r * r
    p = 1.0 / 355687428096000.0
    p = p * r2 + -1.0 / 1307674368000.0
    p = p * r2 + 1.0 / 6227020800.0
    p = p * r2 + -1.0 / 39916800.0
    p = p * r2 + 1.0 / 362880.0
    p = p * r2 + -1.0 / 5040.0
    p = p * r2 + 1.0 / 120.0
    p = p * r2 + -1.0 / 6.0
    return r + r * r2 * p


@njit(inline="always", error_model="numpy")
def p_cos_small(r):      # |r| <= pi/4, Taylor to r^16
    r2 = r * r
    q = 1.0 / 20922789888000.0
    q = q * r2 + -1.0 / 87178291200.0
    q = q * r2 + 1.0 / 479001600.0
    q = q * r2 + -1.0 / 3628800.0
    q = q * r2 + 1.0 / 40320.0
    q = q * r2 + -1.0 / 720.0
    q = q * r2 + 1.0 / 24.0
    q = q * r2 + -0.5
    return 1.0 + r2 * q


@njit(inline="always", error_model="numpy")
def p_sin(a):
    """sin(a), |a| < 1e5: quadrant reduction (Cody-Waite, two-part pi/2), then the kernels."""
    n = np.floor(a * 0.6366197723675814 + 0.5)
    r = (a - n * PIO2_HI) - n * PIO2_LO
    q = np.int64(n) & 3
    s, c = _sin_kernel(r), p_cos_small(r)     # both, then selects: no branches to vectorise
    t = c if (q & 1) != 0 else s
    return -t if (q & 2) != 0 else t


@njit(error_model="numpy")
def elementary_errors(xs):
    """Max relative error of p_exp, p_log, p_sin against libm on xs in [-1, 1] (scaled)."""
    worst = np.zeros(3)
    for x in xs:
        a, b = 8.0 * x, math.exp(8.0 * x)
        worst[0] = max(worst[0], abs(p_exp(a) / b - 1.0))
        y = math.exp(10.0 * x)
        ly = math.log(y)
        worst[1] = max(worst[1], abs(p_log(y) - ly) / max(abs(ly), 1.0))
        s = math.sin(30.0 * x)
        worst[2] = max(worst[2], abs(p_sin(30.0 * x) - s) / max(abs(s), 1e-3))
    return worst


# --- the RHS: structure of arrays, one lane per plant ---------------------------------------
# Columns of the per-plant constant table C (what a lockstep core would precompute).
(C_AREA, C_BASE, C_PA, C_INV_RHO_A, C_K, C_INV_G, C_LPR_CRIT, C_PSI_CHOKED, C_CDA,
 C_SQRT_PA_RHO_A, C_FLOW, C_XPORT, C_THETA_SCALE, C_KPEAK, C_IMAX, C_REQ, C_LEQ, C_INV_TAU,
 C_VBUS, C_INV_LEQ, C_COG, C_COG_SCALE, C_FC, C_VISC, C_INV_MASS) = range(25)
SECTOR = math.pi / 3.0


def constant_table(P: np.ndarray) -> np.ndarray:
    """C (25 x N) from packed parameter rows P (N x N_PARAMS): current drive, six-step only."""
    from lg_env.plant import layout as L
    assert np.all(P[:, L.P_MODE] == L.DRIVE_CURRENT) and np.all(P[:, L.P_COMM] == L.COMM_SIX_STEP)
    g = P[:, L.P_GAMMA]
    C = np.empty((25, P.shape[0]))
    C[C_AREA], C[C_BASE], C[C_PA] = P[:, L.P_AREA], P[:, L.P_XTDC] + P[:, L.P_CLEAR], P[:, L.P_PA]
    C[C_INV_RHO_A], C[C_K], C[C_INV_G] = 1.0 / P[:, L.P_RHO_A], P[:, L.P_K], 1.0 / g
    C[C_LPR_CRIT], C[C_PSI_CHOKED], C[C_CDA] = (P[:, L.P_LOG_PR_CRIT], P[:, L.P_PSI_CHOKED],
                                                P[:, L.P_CDA])
    C[C_SQRT_PA_RHO_A] = np.sqrt(P[:, L.P_PA] * P[:, L.P_RHO_A])
    C[C_FLOW], C[C_XPORT] = 2.0 * g / (g - 1.0), P[:, L.P_XPORT]
    C[C_THETA_SCALE], C[C_KPEAK], C[C_IMAX] = math.pi / P[:, L.P_POLE], P[:, L.P_KF], P[:, L.P_IMAX]
    C[C_REQ], C[C_LEQ], C[C_INV_TAU] = 2.0 * P[:, L.P_R], 2.0 * P[:, L.P_L], 1.0 / P[:, L.P_TAU_I]
    C[C_VBUS], C[C_INV_LEQ] = P[:, L.P_VBUS], 1.0 / (2.0 * P[:, L.P_L])
    C[C_COG], C[C_COG_SCALE] = P[:, L.P_COG], 2.0 * math.pi / P[:, L.P_COG_PERIOD]
    C[C_FC], C[C_VISC], C[C_INV_MASS] = P[:, L.P_FC], P[:, L.P_VISC], 1.0 / P[:, L.P_MASS]
    return C


@njit(inline="always", error_model="numpy")
def _cylinder(m, vol, pa, inv_rho_a, k, inv_g, lpr_crit, psi_choked, cda, sqrt_pa_rho_a, flow):
    """(p, dm/dt) of a closed cylinder: gas_spring.pressure_and_leak without branches."""
    rho = m / vol
    lr = p_log(rho * inv_rho_a)
    p = pa * p_exp(k * lr)
    lpr = -abs(k * lr)
    r = pa / p if p > pa else p / pa
    q = p_exp(lpr * inv_g)
    psi = math.sqrt(max(flow * (q * q - r * q), 0.0))
    psi = psi_choked if lpr <= lpr_crit else psi
    # abs: lets LLVM prove the argument >= 0 and use the vectorisable sqrt intrinsic
    dm = -cda * math.sqrt(abs(p * rho)) * psi if p > pa else cda * sqrt_pa_rho_a * psi
    return p, (0.0 if p == pa else dm)


@njit(error_model="numpy")
def rhs_soa(Y, cmd, direction, C, out):
    """dynamics.derivatives (sliding, current drive, six-step) for every column of Y (5 x N),
    into the columns of out (8 x N)."""
    for e in range(Y.shape[1]):
        x, v, m1, m2, i = Y[0, e], Y[1, e], Y[2, e], Y[3, e], Y[4, e]
        area, base, pa, xp = C[C_AREA, e], C[C_BASE, e], C[C_PA, e], C[C_XPORT, e]
        ira, k, ig, lc = C[C_INV_RHO_A, e], C[C_K, e], C[C_INV_G, e], C[C_LPR_CRIT, e]
        pc, cda, sq, fl = C[C_PSI_CHOKED, e], C[C_CDA, e], C[C_SQRT_PA_RHO_A, e], C[C_FLOW, e]
        p1, dm1 = _cylinder(m1, area * (base - x), pa, ira, k, ig, lc, pc, cda, sq, fl)
        p2, dm2 = _cylinder(m2, area * (base + x), pa, ira, k, ig, lc, pc, cda, sq, fl)
        c1, c2 = x > xp, x < -xp
        p1, dm1 = (p1 if c1 else pa), (dm1 if c1 else 0.0)
        p2, dm2 = (p2 if c2 else pa), (dm2 if c2 else 0.0)
        theta = x * C[C_THETA_SCALE, e] - SECTOR / 2.0
        u = theta - SECTOR * np.floor(theta * (1.0 / SECTOR)) - SECTOR / 2.0
        kf = C[C_KPEAK, e] * p_cos_small(u)
        emf = kf * v
        imax, vbus, r_eq = C[C_IMAX, e], C[C_VBUS, e], C[C_REQ, e]
        i_set = min(max(cmd[e], -imax), imax)
        vt = emf + r_eq * i_set + C[C_LEQ, e] * (i_set - i) * C[C_INV_TAU, e]
        vt = min(max(vt, -vbus), vbus)
        f_fric = -direction[e] * C[C_FC, e] - C[C_VISC, e] * v
        f = area * (p2 - p1) - C[C_COG, e] * p_sin(x * C[C_COG_SCALE, e]) + kf * i + f_fric
        out[0, e], out[1, e], out[2, e], out[3, e] = v, f * C[C_INV_MASS, e], dm1, dm2
        out[4, e] = (vt - r_eq * i - emf) * C[C_INV_LEQ, e]
        out[5, e], out[6, e], out[7, e] = vt * i, i * i, f_fric * v


def shipped_rhs():
    """The shipped RHS over N plants (one P row each), compiled here."""
    from lg_env.plant import layout as L
    from lg_env.plant.dynamics import derivatives

    @njit(error_model="numpy")
    def rhs_shipped(Y, cmd, direction, P, out):
        for e in range(Y.shape[1]):
            x, xp = Y[0, e], P[e, L.P_XPORT]
            a = derivatives(x, Y[1, e], Y[2, e], Y[3, e], Y[4, e], cmd[e], x > xp, x < -xp,
                            False, direction[e], False, P[e])
            for j in range(8):
                out[j, e] = a[j]
    return rhs_shipped


def random_states(P: np.ndarray, rng: np.random.Generator):
    """Plants spread over the stroke (both, one or no cylinder closed), moving, with current."""
    from lg_env.plant import layout as L
    from lg_env.plant.gas_spring import volume
    n = P.shape[0]
    Y = np.empty((5, n))
    Y[0] = rng.uniform(-0.034, 0.034, n)
    Y[1] = rng.uniform(-5.0, 5.0, n)
    trapped = np.array([P[e, L.P_RHO_A] * volume(P[e, L.P_XPORT], 1.0, P[e]) for e in range(n)])
    Y[2] = trapped * rng.uniform(0.8, 1.0, n)
    Y[3] = trapped * rng.uniform(0.8, 1.0, n)
    Y[4] = rng.uniform(-34.0, 34.0, n)
    return Y, rng.uniform(-40.0, 40.0, n), np.where(Y[1] >= 0.0, 1.0, -1.0)


def time_kernel(fn, args, n: int, repeats: int, calls: int) -> float:
    """Best ns per plant of fn(*args) over repeats x calls."""
    fn(*args)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn(*args)
        best = min(best, (time.perf_counter() - t0) / calls / n * 1e9)
    return best


def plants(n: int) -> np.ndarray:
    """N packed nominal parameter rows (current drive, six-step), as the default env has."""
    import gymnasium as gym
    import lg_env  # noqa: F401
    env = gym.make("FreePistonStart-v0").unwrapped
    return np.repeat(env.P[None, :], n, axis=0)


def rhs_inputs(n: int, seed: int):
    """(shipped args, lockstep args, max relative difference of their results per component)."""
    P = plants(n)
    C = constant_table(P)
    Y, cmd, direction = random_states(P, np.random.default_rng(seed))
    out_soa, out_ref = np.empty((8, n)), np.empty((8, n))
    shipped = shipped_rhs()
    rhs_soa(Y, cmd, direction, C, out_soa)
    shipped(Y, cmd, direction, P, out_ref)
    scale = np.maximum(np.abs(out_ref).max(axis=1, keepdims=True), 1e-300)
    max_rel = float(np.max(np.abs(out_soa - out_ref) / scale))
    return (shipped, (Y, cmd, direction, P, out_ref)), (Y, cmd, direction, C, out_soa), max_rel


def measure_rhs(n: int, repeats: int, seed: int) -> dict:
    (shipped, shipped_args), soa_args, max_rel = rhs_inputs(n, seed)
    asm = rhs_soa.inspect_asm(rhs_soa.signatures[0])
    calls = max(1, 2_000_000 // n)
    return {"num_envs": n, "max_rel_diff_vs_shipped": max_rel,
            "shipped_ns": time_kernel(shipped, shipped_args, n, repeats, calls),
            "soa_ns": time_kernel(rhs_soa, soa_args, n, repeats, calls),
            "zmm_instructions": asm.count("zmm"), "ymm_instructions": asm.count("ymm")}


# --- the environment-level measurements -------------------------------------------------------
def cartpole_ns_per_step(n: int, iters: int, repeats: int, seed: int) -> float:
    """Best ns per sub-env step of CartPole-v1's vector env: the bench's own timer."""
    import gymnasium as gym
    from lg_env.bench import time_vector
    run = time_vector(lambda: gym.make_vec("CartPole-v1", num_envs=n,
                                           vectorization_mode="vector_entry_point"), iters, seed)
    return 1e9 / max(run()[0] for _ in range(repeats))


def substep_rows(n: int, iters: int, seed: int) -> list[dict]:
    """Per substep: the convergence test's 34 A bang-bang command sequence replayed against its
    25-us reference (error, and whether within the test's tolerances), and the batched env's RK4
    steps per sub-env step under random actions with that substep."""
    from lg_env.bench import rk4_steps_per_step
    sys.path.insert(0, str(REPO / "tests"))
    from test_integrator import _record, _replay   # the test's own record/replay
    from lg_env.config import load_plant_config
    cfg = load_plant_config()
    cmds, _ = _record(cfg, 200.0)
    ref = _replay(cfg, 25.0, cmds)
    rows = []
    for us in (200.0, 250.0, 1000.0 / 3.0, 500.0):
        t = _replay(cfg, us, cmds)
        pos, pres = np.max(np.abs(t[:, 0] - ref[:, 0])), np.max(np.abs(t[:, 1:] - ref[:, 1:]))
        rows.append({"substep_us": us, "substeps_per_ms": 1000.0 / us,
                     "rk4_steps_per_step": rk4_steps_per_step(n, iters, seed,
                                                              plant={"substep": us}),
                     "position_error_mm": float(pos), "pressure_error_bar": float(pres),
                     "within_test_tolerance": bool(pos < 0.01 and pres < 0.05)})
    return rows


def forced_width_rhs(n: int, repeats: int, seed: int, width: int) -> dict | None:
    """measure_rhs in a fresh interpreter with LLVM's loop vector width forced."""
    out = subprocess.run([sys.executable, __file__, "--_rhs-only", str(n), "--force-width",
                          str(width), "--repeats", str(repeats), "--seed", str(seed)],
                         capture_output=True, text=True, cwd=REPO)
    if out.returncode != 0:
        print(out.stderr, file=sys.stderr)
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


def print_report(r: dict) -> None:
    e = r["elementary_max_rel_error"]
    print(f"N = {r['num_envs']}, {r['cores']} cores, {r['machine']['cpu_model']} "
          f"({r['machine']['host_cpu']}); polynomial "
          f"exp/log/sin max rel error {e['exp']:.1e} / {e['log']:.1e} / {e['sin']:.1e}")
    print(f"CartPole vector env: {r['cartpole_ns_per_step']:.0f} ns per sub-env step")
    for name, x in r["rhs"].items():
        if x:
            print(f"RHS per plant ({name}): shipped {x['shipped_ns']:.1f} ns, lockstep SoA "
                  f"{x['soa_ns']:.1f} ns (max rel diff {x['max_rel_diff_vs_shipped']:.1e}; "
                  f"ymm/zmm instructions {x['ymm_instructions']}/{x['zmm_instructions']})")
    print(f"\n{'substep us':>10} {'pos err mm':>10} {'p err bar':>9} {'in tol':>6} "
          f"{'RK4/step':>8} {'floor ns':>8} {'best ratio 1 core':>17} {'all cores':>9}")
    for s in r["substep"]:
        print(f"{s['substep_us']:>10.1f} {s['position_error_mm']:>10.4f} "
              f"{s['pressure_error_bar']:>9.4f} {str(s['within_test_tolerance']):>6} "
              f"{s['rk4_steps_per_step']:>8.2f} {s['floor_ns_one_core']:>8.0f} "
              f"{s['best_ratio_one_core']:>17.2f} {s['best_ratio_all_cores']:>9.2f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, help="write the result here")
    ap.add_argument("--num-envs", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--force-width", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--_rhs-only", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    for flag, value in (("--num-envs", args.num_envs), ("--repeats", args.repeats)):
        if not 1 <= value <= 65536:
            ap.error(f"{flag} must be an integer in [1, 65536], got {value}")
    import llvmlite.binding as llvm
    # Before anything compiles: the RHS loop reads 4 arrays and writes 8 rows of one, more
    # run-time alias checks than LLVM's default budget allows (the loop would stay scalar).
    llvm.set_option("", "-runtime-memory-check-threshold=200")
    llvm.set_option("", "-vectorize-memory-check-threshold=1000")
    if args.force_width:
        llvm.set_option("", f"-force-vector-width={args.force_width}")
    sys.path.insert(0, str(REPO))
    if args._rhs_only:
        print(json.dumps(measure_rhs(args._rhs_only, args.repeats, args.seed)))
        return 0

    from lg_env.bench import machine_info, versions
    machine = machine_info() | {"host_cpu": llvm.get_host_cpu_name()}     # load at the start
    n = args.num_envs
    errs = elementary_errors(np.random.default_rng(args.seed).uniform(-1.0, 1.0, 200_000))
    rhs = {"default_width": measure_rhs(n, args.repeats, args.seed)}
    if "avx512f" in llvm.get_host_cpu_features().flatten():
        rhs["forced_8_lanes"] = forced_width_rhs(n, args.repeats, args.seed, 8)
    iters = max(10, 200_000 // n)
    cartpole = cartpole_ns_per_step(n, iters, args.repeats, args.seed)
    substeps = substep_rows(n, iters, args.seed)
    cores = len(os.sched_getaffinity(0))
    fastest = min(r["soa_ns"] for r in rhs.values() if r)
    for r in substeps:       # the floor: RHS evaluations alone, at the fastest RHS measured
        r["floor_ns_one_core"] = r["rk4_steps_per_step"] * 4.0 * fastest
        r["best_ratio_one_core"] = cartpole / r["floor_ns_one_core"]
        r["best_ratio_all_cores"] = cartpole / (r["floor_ns_one_core"] / cores)
    result = {
        "num_envs": n, "seed": args.seed, "cores": cores,
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "machine": machine | {"load_average_end": os.getloadavg()},
        "versions": versions() | {"llvmlite": metadata.version("llvmlite")},
        "elementary_max_rel_error": {"exp": errs[0], "log": errs[1], "sin": errs[2]},
        "cartpole_ns_per_step": cartpole, "fastest_rhs_ns": fastest, "rhs": rhs,
        "substep": substeps,
    }
    print_report(result)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
