"""The batched closed loop: many Monte Carlo runs of one plant advanced together.

Same equations and metrics as :mod:`resnet_mc.kernels.closed_loop` (see its docstring: the
tracking error eq: e, the control law eq:u, the adaptation law eq:adaptation_law, the
Euler step of eq: xDot), laid out for SIMD: every per-run quantity is a lane array
(:mod:`~resnet_mc.kernels._lanes`, one run per lane), so each matrix–vector product, tanh
and weight update is one vector operation across runs. The network's two passes are
:mod:`~resnet_mc.kernels.batched_network`'s, the plant's drift and the reference table
:mod:`~resnet_mc.kernels.batched_plant`'s; this module owns the time loop around them.

How it is made fast
-------------------
- The kernel is built per (n, w, lanes) with those sizes as compile-time constants
  (:func:`batch_kernel_for`): the loops over a matrix's rows and columns are unrolled in
  chunks and the loop over lanes has a constant trip count. The helpers that receive the
  sizes (the two passes, one matrix's forward product, one matrix's backward/update pass,
  the plant) are plain jit functions at module level, compiled once per distinct set of
  constant arguments; only the innermost chunk loops are inlined at Numba IR level.
  (Inlining the helpers themselves gave the same machine code but made Numba deep-copy
  their IR into every call site: ≈ 50 s instead of ≈ 10 s to compile one kernel. A jitted
  closure of the factory among them would change the kernel's cache key in every process,
  and Numba's cache would never hit.)
- Flat lane arrays, unsigned indices and constant row distances let LLVM prove that the
  rows of θ it streams through do not overlap, so it vectorizes nearly every loop
  (checked with its remarks).
- The backward signal g_φ = V g_z and the weight update are one pass over θ (a few rows at
  a time, few enough for LLVM's runtime alias checks), after the forward pass's read: θ is
  streamed twice per step, the minimum for a forward then a reverse pass. Every law runs
  the same pass (the plain gradient law's decay is 1, and 1·θ̂ = θ̂ exactly), so the
  kernel holds one copy of it.
- ‖θ̂‖ (the divergence test) is not summed every step: each lane carries a rigorous upper
  bound, |decay|·bound + ‖Δθ̂‖ with ‖Δθ̂‖² = Σ over matrices of ‖hs‖²‖g_z‖² (each update is
  the outer product hs ⊗ g_z), widened for rounding. Only a bound near the threshold costs
  the exact sum, taken in the per-run kernel's order, so both kernels stop every run at
  the same step.
- Lane arrays start on 64-byte boundaries, so that no 512-bit load splits a cache line
  (:mod:`resnet_mc.kernels._numba_target` lets LLVM use 512-bit vectors where the CPU has them).
- Work queue: a lane whose run finishes or escapes takes the next run of the batch at once,
  so lanes never idle while runs are left (diverging architectures cost only the steps they
  actually take). Lanes therefore sit at different times; the reference x_d(t_i), ẋ_d(t_i)
  shared by all runs is tabulated once per call and gathered per lane.
- tanh, sin and sech are :mod:`~resnet_mc.kernels.elementary`'s vectorizable versions.

Scenarios (:mod:`~resnet_mc.kernels.scenario`) are run-time data: the factory builds one
kernel per (n, w, lanes, :class:`~resnet_mc.kernels.scenario.Variant`), and a user's plant, a
given reference, a disturbance and measurement noise are read from the scenario's arrays,
each tested once per step outside the loops over lanes (their cost: docs/speed.md), so that
a new plant of compiled shapes compiles no kernel. A user's plant is called
once per busy lane and step (it is scalar code), through the C callback after the scenario's
arrays (:mod:`~resnet_mc.kernels.user_plant`): a function argument, not a closure, so the
kernel is cached like the others; a lane whose plant fails stops its run with
``plant_fault`` (:mod:`~resnet_mc.kernels.closed_loop`); a given reference replaces the table
computed here; a disturbance is added in the Euler step; under measurement noise the
network and the control law see x̂ = x + v, gathered per lane like the reference.

Every lane performs exactly the floating-point operations of the per-run kernel in the same
order, so the two agree bit for bit (tested).
"""

from __future__ import annotations

import math

import numpy as np

from resnet_mc.kernels._jit import jit
from resnet_mc.kernels._lanes import u64, zeros_aligned
from resnet_mc.kernels.activation import TANH
from resnet_mc.kernels.batched_network import forward_pass, reverse_pass, work_arrays
from resnet_mc.kernels.batched_plant import basis_drift, reference_table, user_drift
from resnet_mc.kernels.closed_loop import (
    ESCAPE_NORM,
    disturbance_kind,
    write_diverged,
    write_finished,
    write_plant_fault,
)
from resnet_mc.kernels.scenario import (
    NO_DISTURBANCE,
    PAPER,
    SHARED_DISTURBANCE,
    Variant,
)
from resnet_mc.kernels.vocabulary import DEFAULT_LANES

#: Rows of the per-lane running sums: Σ(q‖e‖² + r‖u‖²), Σ‖e‖², Σ‖f̃‖², Σ‖u‖² over the steps
#: taken, and the largest ‖e‖ over the second half of the horizon (e_tail_max).
_COST, _E_SQ, _F_TILDE_SQ, _U_SQ, _TAIL_MAX = range(5)
_N_SUMS = 5
#: Factor covering the rounding in one step's update of θ̂ and in its bound (relative
#: errors of order (width + 3)·2⁻⁵³, far below 1e-12 for any width this package builds).
_BOUND_GROWTH = 1.0 + 1e-12
#: A bound of ‖θ̂‖ below this proves that the exact sum of squares is below ESCAPE_NORM²,
#: whatever its rounding (relative n_weights·2⁻⁵³ < 1e-9).
_SURELY_INSIDE = ESCAPE_NORM * (1.0 - 1e-9)


@jit
def _start_lane(s, run, theta0, x0, theta, x, sums, lane_step, lane_run, theta_bound,
                lanes):
    """Put run ``run`` (its initial weights and state, zero sums) into lane ``s``.

    ``run = -1`` leaves the lane idle, with zero weights: it keeps stepping with the others
    (the loops run over all lanes) but is never written out.
    """
    lane_run[s] = run
    lane_step[s] = 0
    theta_bound[s] = np.inf  # no bound yet: the first step computes ‖θ̂‖ itself
    for c in range(_N_SUMS):
        sums[c * lanes + s] = 0.0
    for j in range(x0.shape[0]):
        x[j * lanes + s] = x0[j]
    for k in range(theta0.shape[1]):
        theta[k * lanes + s] = theta0[run, k] if run >= 0 else 0.0


@jit
def _write_stopped(metrics, run, i, dt, lane_fault, s):
    """A user's plant's lane that escaped at step i: its plant failed there (the step's
    f was not finite, :func:`~.batched_plant.user_drift`), or its run diverged."""
    if lane_fault[s] != 0:
        write_plant_fault(metrics, run, i, dt, lane_fault[s])
        lane_fault[s] = 0
    else:
        write_diverged(metrics, run, i + 1, dt)


_KERNELS: dict[tuple, object] = {}


def batch_kernel_for(n: int, width: int, lanes: int = DEFAULT_LANES, variant: Variant = PAPER):
    """The batched closed-loop kernel for state width n, hidden width w and ``lanes`` lanes.

    Every matrix of a layout built by :func:`~resnet_mc.kernels.layout.network_layout`
    is n×w (a block's first), w×w (middle) or w×n (last); the returned kernel has these
    sizes and the activation (``variant``) as compile-time constants. A user's plant, a
    given reference, a disturbance and measurement noise are run-time data: one kernel runs
    every scenario of a network. Built once per (n, w, lanes, variant) and process; its
    machine code is loaded from Numba's cache after the first process (a user's plant is an
    argument, :mod:`~resnet_mc.kernels.user_plant`).
    """
    key = (int(n), int(width), int(lanes), int(variant.activation))
    if key not in _KERNELS:
        _KERNELS[key] = _make_batch_kernel(*key)
    return _KERNELS[key]


def _make_batch_kernel(n: int, w: int, lanes: int, activation: int):  # noqa: C901 - one loop
    signal_rows = max(n, w)  # the packing of the reverse pass's signals (batched_network)
    decay_row = 2 * signal_rows  # of backprop_in
    norm_row = signal_rows  # of backprop_out: ‖Δθ̂‖²

    @jit
    def batch_kernel(A, x0, omega, theta0, fan_in, fan_out, offset, block_start, shortcut,
                     act_offset, dt, n_steps, sigma_e, sigma_s, gamma, adaptation,
                     sigma_theta, gradient_layout, q, r, metrics, scenario):
        """Simulate every row of ``theta0`` (B, P); write ``metrics[b]`` for each run b.

        Columns of ``metrics`` are :data:`~resnet_mc.kernels.closed_loop.METRIC_FIELDS`;
        arguments as in the per-run kernel
        (:func:`~resnet_mc.kernels.closed_loop.per_run_kernel_for`). ``fan_in`` and
        ``fan_out`` must follow the n×w, w×w, w×n pattern the kernel was built for.
        """
        # A scenario's parts are run-time data, read where their arrays are not empty
        # (simulate.kernel_scenario); each is tested once per step, outside the lane loops.
        n_runs = theta0.shape[0]
        n_weights = theta0.shape[1]
        layout_arrays = (fan_in, fan_out, offset, block_start, act_offset)
        if scenario[1].shape[0] > 0:
            xd_table, xd_dot_table = scenario[1], scenario[2]
        else:
            xd_table, xd_dot_table = reference_table(omega, dt, n_steps)
        disturbance = disturbance_kind(scenario[3], scenario[4])
        noise = scenario[5].shape[0] > 0
        user_plant = scenario[9][0] != 0  # f = drift(x, t, params) through scenario[6]
        theta = zeros_aligned(n_weights * lanes)
        x = zeros_aligned(n * lanes)
        e = zeros_aligned(n * lanes)
        xd = zeros_aligned(n * lanes)
        xd_dot = zeros_aligned(n * lanes)
        u = zeros_aligned(n * lanes)
        phi = zeros_aligned(n * lanes)
        f = zeros_aligned(n * lanes)
        y = zeros_aligned(6 * n * lanes)
        x_seen = zeros_aligned(n * lanes)  # x̂ = x + v, ê = x̂ − x_d under noise
        e_seen = zeros_aligned(n * lanes)
        e_seen_sq = np.zeros(lanes)
        d = zeros_aligned(n * lanes)  # each lane's d(t_i)
        x_lane = np.zeros(n)  # a user's plant's x and f of one lane
        f_lane = np.zeros(n)
        lane_fault = np.zeros(lanes, dtype=np.int64)  # its plant failed this step
        work = work_arrays(act_offset[act_offset.shape[0] - 1], n, signal_rows, lanes)
        if activation == TANH:
            slopes = work[0]  # never read: tanh's φ′ comes from φ
        else:
            slopes = zeros_aligned(act_offset[act_offset.shape[0] - 1] * lanes)
        backprop_in, backprop_out = work[3], work[4]
        sums = np.zeros(_N_SUMS * lanes)  # rows _COST … _TAIL_MAX
        e_sq = np.zeros(lanes)  # ‖e‖², ‖u‖², ‖f̃‖² of this step and ‖x‖² after it
        u_sq = np.zeros(lanes)
        f_tilde_sq = np.zeros(lanes)
        x_sq = np.zeros(lanes)
        # what the controller sees: x̂, ê and ‖ê‖² under noise, else x, e and ‖e‖²
        x_control = x_seen if noise else x
        e_control = e_seen if noise else e
        e_control_sq = e_seen_sq if noise else e_sq
        lane_step = np.zeros(lanes, dtype=np.int64)  # steps taken by the lane's run
        lane_run = np.full(lanes, -1, dtype=np.int64)  # -1: idle
        theta_bound = np.zeros(lanes)  # per lane: an upper bound of ‖θ̂‖ (see below)
        dt_gamma = dt * gamma
        for s in range(lanes):
            backprop_in[decay_row * lanes + s] = 1.0
        # ---- fill the lanes ----
        for s in range(lanes):
            _start_lane(s, s if s < n_runs else -1, theta0, x0, theta, x, sums, lane_step,
                        lane_run, theta_bound, lanes)
        next_run = min(lanes, n_runs)
        live = next_run
        while live > 0:
            # ---- reference, tracking error ----
            for s in range(lanes):
                e_sq[s] = 0.0
                u_sq[s] = 0.0
                f_tilde_sq[s] = 0.0
            for s in range(lanes):  # gather each lane's x_d(t), ẋ_d(t)
                row = lane_step[s]
                for j in range(n):
                    xd[j * lanes + s] = xd_table[row, j]
                    xd_dot[j * lanes + s] = xd_dot_table[row, j]
            for j in range(n):
                for s in range(lanes):
                    ej = x[j * lanes + s] - xd[j * lanes + s]
                    e[j * lanes + s] = ej
                    e_sq[s] += ej * ej
            if noise:  # what the controller sees: x̂ = x + v, ê = x̂ − x_d
                for s in range(lanes):
                    e_seen_sq[s] = 0.0
                for s in range(lanes):
                    run = max(lane_run[s], 0)  # an idle lane reads some run's noise
                    row = lane_step[s]
                    for j in range(n):
                        xj = x[j * lanes + s] + scenario[5][run, row, j]
                        x_seen[j * lanes + s] = xj
                        ej = xj - xd[j * lanes + s]
                        e_seen[j * lanes + s] = ej
                        e_seen_sq[s] += ej * ej
            # ---- network Φ(x; θ̂) and plant f = A y(x) ----
            forward_pass(theta, x_control, phi, work, slopes, layout_arrays, shortcut,
                         activation, n, w, lanes)
            if user_plant:
                user_drift(scenario[6], scenario[0], x, x_lane, f_lane, f, n, lanes, lane_run,
                           lane_fault, scenario[7], lane_step, dt)
            else:
                basis_drift(A, x, y, f, n, lanes)
            # ---- control law and running sums ----
            for j in range(n):
                for s in range(lanes):
                    ej = e_control[j * lanes + s]
                    sgn_e = 1.0 if ej > 0.0 else (-1.0 if ej < 0.0 else 0.0)
                    uj = xd_dot[j * lanes + s] - phi[j * lanes + s] - sigma_e * ej \
                        - sigma_s * sgn_e
                    u[j * lanes + s] = uj
                    u_sq[s] += uj * uj
                    f_tilde = f[j * lanes + s] - phi[j * lanes + s]
                    f_tilde_sq[s] += f_tilde * f_tilde
            for s in range(lanes):
                sums[_COST * lanes + s] += q * e_sq[s] + r * u_sq[s]
                sums[_E_SQ * lanes + s] += e_sq[s]
                sums[_F_TILDE_SQ * lanes + s] += f_tilde_sq[s]
                sums[_U_SQ * lanes + s] += u_sq[s]
                if 2 * lane_step[s] >= n_steps:
                    sums[_TAIL_MAX * lanes + s] = max(sums[_TAIL_MAX * lanes + s],
                                                      math.sqrt(e_sq[s]))
            # ---- adaptation law: reverse pass fused with the update ----
            if adaptation == 1:
                for s in range(lanes):
                    backprop_in[decay_row * lanes + s] = \
                        1.0 - dt * sigma_theta * math.sqrt(e_control_sq[s])
            elif adaptation == 2:
                for s in range(lanes):
                    backprop_in[decay_row * lanes + s] = 1.0 - dt * sigma_theta
            for s in range(lanes):
                backprop_out[norm_row * lanes + s] = 0.0
            if adaptation != 0 or dt_gamma != 0.0:  # γ = 0: a frozen network keeps θ̂(0)
                reverse_pass(theta, e_control, work, slopes, layout_arrays, shortcut,
                             activation, dt_gamma, gradient_layout, n, w, signal_rows, lanes)
            # ---- Euler step of the plant ----
            for s in range(lanes):
                x_sq[s] = 0.0
            if disturbance != NO_DISTURBANCE:
                for s in range(lanes):  # gather each lane's d(t_i), like x_d
                    run = max(lane_run[s], 0)
                    row = lane_step[s]
                    if disturbance == SHARED_DISTURBANCE:
                        for j in range(n):
                            d[j * lanes + s] = scenario[3][row, j]
                    else:
                        for j in range(n):
                            d[j * lanes + s] = scenario[4][run, row, j]
                for j in range(n):
                    for s in range(lanes):
                        xj = x[j * lanes + s] + dt * (f[j * lanes + s] + u[j * lanes + s]
                                                      + d[j * lanes + s])
                        x[j * lanes + s] = xj
                        x_sq[s] += xj * xj
            else:
                for j in range(n):
                    for s in range(lanes):
                        xj = x[j * lanes + s] + dt * (f[j * lanes + s] + u[j * lanes + s])
                        x[j * lanes + s] = xj
                        x_sq[s] += xj * xj
            # ---- per lane: escaped, finished, or go on; refill from the queue ----
            for s in range(lanes):
                i = lane_step[s]  # the step just taken
                # ‖θ̂‖ ≤ |decay|·(bound before) + ‖Δθ̂‖, rounding included (_BOUND_GROWTH);
                # only a bound near the threshold costs the exact sum, taken over θ̂ in
                # the per-run kernel's order, so both decide alike to the last bit
                bound = (abs(backprop_in[decay_row * lanes + s]) * theta_bound[s]
                         + math.sqrt(backprop_out[norm_row * lanes + s])) * _BOUND_GROWTH
                if not bound <= _SURELY_INSIDE:
                    theta_sq = 0.0
                    for k in range(n_weights):
                        theta_k = theta[u64(k * lanes + s)]
                        theta_sq += theta_k * theta_k
                    bound = math.sqrt(theta_sq)
                theta_bound[s] = bound
                escaped = not (math.sqrt(x_sq[s]) <= ESCAPE_NORM and bound <= ESCAPE_NORM)
                if lane_run[s] < 0:
                    done = escaped  # idle lane: only keep its dummy state bounded
                elif escaped:  # diverged, or a user's plant failed (x is then NaN or ±inf)
                    _write_stopped(metrics, lane_run[s], i, dt, lane_fault, s)
                    done = True
                elif i + 1 == n_steps:
                    e_final_sq = 0.0
                    for j in range(n):
                        ej = x[j * lanes + s] - xd_table[n_steps, j]
                        e_final_sq += ej * ej
                    write_finished(metrics, lane_run[s], n_steps, dt, sums[_COST * lanes + s],
                                   sums[_E_SQ * lanes + s], sums[_F_TILDE_SQ * lanes + s],
                                   sums[_U_SQ * lanes + s], math.sqrt(e_final_sq),
                                   sums[_TAIL_MAX * lanes + s])
                    done = True
                else:
                    lane_step[s] = i + 1
                    done = False
                if done:
                    if lane_run[s] >= 0:
                        live -= 1
                    run = next_run if next_run < n_runs else -1  # one call: one compile
                    _start_lane(s, run, theta0, x0, theta, x, sums, lane_step, lane_run,
                                theta_bound, lanes)
                    if run >= 0:
                        next_run += 1
                        live += 1

    return batch_kernel
