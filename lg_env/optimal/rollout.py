"""Compiled rollouts: action sequences played through the environment's own compiled step.

Everything here calls :func:`lg_env.envs.task.env_step` (the very function ``env.step`` calls)
on copies of the environment's state ``S``, parameters ``P`` and task ``T`` arrays, and reads
only the task's info rows (``I_*``): time, velocity, turning points, peak pressure. Nothing reads
the plant's internals, so a new drive model inside ``lg_env.plant`` needs no change here.

Actions are rounded to float32 before they are applied, as ``env.step`` receives them from a
``Box(float32)`` action, so a sequence found here replays bit for bit through ``env.step``.

A *stroke plan* generates the actions: stroke j runs from turning point j-1 (t = 0 for the first)
to turning point j, in direction d_j (d_1 given, then alternating). Within stroke j the action is
+d_j (full current along the motion) until a switching time tau_j, then -d_j (full current
against it, which after the turning point is the push of stroke j+1). A switch inside a control
period gives that period the time-weighted mean action, so that the actions depend continuously
on tau_j. tau_j is either

* ``feedback`` (strokes 1 .. n_feedback): the predicted time of the turning point minus a lead,
  the prediction being |v| / |a| with a from the last two velocity readings (a greedy pump);
* ``offset`` (the next len(offsets) strokes): the estimated time of turning point j-1 plus a
  given offset; strokes after those are ``feedback`` strokes again.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lg_env.envs import task

# Rows of the turning-point record written by run_stroke_plan.
TP_POSITION_MM, TP_TIME_S = 0, 1
# Entries of the statistics vector written by run_stroke_plan.
(ST_MAX_TP_MM, ST_PEAK_P_BAR, ST_END_TIME_S, ST_HEAD_X_MM) = range(4)
N_STATS = 4


@njit(cache=True, error_model="numpy")
def _switch_action(direction: float, tau: float, t0: float, dt: float) -> float:
    """Action over [t0, t0 + dt) for +direction before tau and -direction after it."""
    if tau >= t0 + dt:
        return direction
    if tau <= t0:
        return -direction
    f = (tau - t0) / dt
    return direction * (2.0 * f - 1.0)


@njit(cache=True, error_model="numpy")
def run_stroke_plan(S0, P, T, n_substeps: int, dt: float, first_direction: float,
                    lead_s: float, n_feedback: int, offsets_s, n_strokes: int, max_steps: int,
                    actions_out, tp_out, stats_out) -> tuple:
    """Play a stroke plan (module docstring) from a copy of S0; returns (outcome, steps, tps).

    Stops at the environment's end of episode, after turning point ``n_strokes``, or after
    ``max_steps`` control periods. actions_out[k] is the action applied in period k (float32
    values); tp_out[:, j] is (position mm, estimated time s) of turning point j + 1.
    """
    S = S0.copy()
    obs = np.zeros(8)
    M = np.zeros((task.N_INFO, 1))
    d = first_direction
    stroke = 1
    tp_count = 0
    t_prev_tp = 0.0
    v_prev = 0.0
    v_prev2 = 0.0
    switched = False
    outcome = task.RUNNING
    max_tp = 0.0
    peak_p = 0.0
    n_tp_max = tp_out.shape[1]
    steps = 0
    stats_out[ST_HEAD_X_MM] = 0.0
    for k in range(max_steps):
        t0 = k * dt
        j = stroke - n_feedback - 1
        if stroke <= n_feedback or j >= offsets_s.shape[0]:
            tau = 1e9
            if not switched and k >= 2:
                a = (v_prev - v_prev2) / dt
                if a * d < 0.0 and v_prev * d > 0.0:
                    tau = t0 + abs(v_prev / a) - lead_s
            action = _switch_action(d, tau, t0, dt)
            if tau < t0 + dt:
                switched = True
        else:
            tau = t_prev_tp + offsets_s[j]
            action = _switch_action(d, tau, t0, dt)
        a32 = float(np.float32(action))
        actions_out[k] = a32
        outcome = task.env_step(S, P, T, a32, n_substeps, obs, M)
        steps = k + 1
        v = M[task.I_V, 0]
        peak_p = max(peak_p, M[task.I_PEAK_P, 0])
        count = int(M[task.I_TP_COUNT, 0])
        if count > tp_count:
            tp_count = count
            x_tp = M[task.I_TP_LAST, 0]
            denom = abs(v_prev) + abs(v)
            t_tp = t0 + (dt * abs(v_prev) / denom if denom > 0.0 else dt)
            if tp_count <= n_tp_max:
                tp_out[TP_POSITION_MM, tp_count - 1] = x_tp
                tp_out[TP_TIME_S, tp_count - 1] = t_tp
            max_tp = max(max_tp, abs(x_tp))
            t_prev_tp = t_tp
            stroke += 1
            d = -d
            switched = False
            v_prev2 = v      # the new stroke's acceleration is estimated from its own readings
        else:
            v_prev2 = v_prev
        v_prev = v
        if outcome == task.HEAD_STRIKE:
            stats_out[ST_HEAD_X_MM] = M[task.I_X, 0]
        if outcome != task.RUNNING or tp_count >= n_strokes:
            break
    stats_out[ST_MAX_TP_MM] = max_tp
    stats_out[ST_PEAK_P_BAR] = peak_p
    stats_out[ST_END_TIME_S] = steps * dt
    return outcome, steps, tp_count


@njit(cache=True, error_model="numpy")
def replay(S0, P, T, n_substeps: int, actions, stats_out) -> tuple:
    """Play a fixed action sequence from a copy of S0; returns (outcome, steps, end time s).

    After the last action the episode is not continued: an unfinished sequence reports RUNNING.
    stats_out receives the largest |turning point| (mm) and the peak pressure (bar).
    """
    S = S0.copy()
    obs = np.zeros(8)
    M = np.zeros((task.N_INFO, 1))
    outcome = task.RUNNING
    max_tp = 0.0
    peak_p = 0.0
    steps = 0
    for k in range(actions.shape[0]):
        outcome = task.env_step(S, P, T, float(np.float32(actions[k])), n_substeps, obs, M)
        steps = k + 1
        peak_p = max(peak_p, M[task.I_PEAK_P, 0])
        if M[task.I_TP_COUNT, 0] > 0:
            max_tp = max(max_tp, abs(M[task.I_TP_LAST, 0]))
        if outcome != task.RUNNING:
            break
    stats_out[ST_MAX_TP_MM] = max_tp
    stats_out[ST_PEAK_P_BAR] = peak_p
    stats_out[ST_END_TIME_S] = M[task.I_TIME, 0] if steps > 0 else 0.0
    return outcome, steps, M[task.I_TIME, 0]



@njit(cache=True, error_model="numpy")
def run_stroke_plans(S0, P, T, n_substeps: int, dt: float, directions, n_strokes, offsets_s,
                     max_steps: int, outcome_out, steps_out, tp_out, tp_count_out,
                     head_x_out) -> None:
    """Many offset-only stroke plans (no feedback strokes) in one compiled call.

    Plan i: first direction ``directions[i]``, ``n_strokes[i]`` strokes whose switching times
    are ``offsets_s[i, :n_strokes[i]]`` after the previous turning point. Writes, per plan, the
    outcome, the steps played, the turning points ``tp_out[i, row, j]`` (rows TP_POSITION_MM,
    TP_TIME_S), their count and the head-strike position. This is what makes a global search
    affordable: thousands of candidate plans per call, with no Python between them.
    """
    K = directions.shape[0]
    actions = np.zeros(max_steps)
    tp = np.zeros((2, tp_out.shape[2]))
    stats = np.zeros(N_STATS)
    for i in range(K):
        outcome, steps, count = run_stroke_plan(
            S0, P, T, n_substeps, dt, directions[i], 0.0, 0, offsets_s[i, :n_strokes[i]],
            n_strokes[i], max_steps, actions, tp, stats)
        outcome_out[i] = outcome
        steps_out[i] = steps
        tp_count_out[i] = count
        n = min(count, tp.shape[1])
        tp_out[i, :, :n] = tp[:, :n]
        head_x_out[i] = stats[ST_HEAD_X_MM]
