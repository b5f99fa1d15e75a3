"""The training of one run as compiled code: :mod:`planner.train_loop` step for step, in numba.

Plain functions over arrays (numba ``@njit(cache=True)``), no objects inside. The per-step
uniforms are read from the run's own PCG64 stream in here (:mod:`planner.stream`: the numbers of
``np.random.default_rng(seed)``, row after row, as the plain loop draws them, but only those a
step reads are computed); the start state of each episode is drawn in Python and handed in
(``starts``). :func:`train_run` returns to its caller when ``starts`` runs out (the caller
refills it and calls again) and after every ``pause_steps`` moves (so that the caller can
report progress). What must survive such a return (the episode under
way, a pending SARSA transition, the convergence tracker) lives in the one-record array
``carry`` (:data:`CARRY`), so a run split over any number of calls is the run made in one.

The plain loop is the specification; ``tests/test_planner_train.py`` holds the two equal bit for
bit. That is why Eq. 4's exponential is :mod:`planner.fastexp`'s, as in the plain loop, the
step size's power the scalar libm ``math.pow`` that both call, and why the arithmetic keeps the
plain loop's order of operations.

Everything compiled into :func:`train_run` is defined in this file, the constants it reads
included: numba's on-disk cache checks only the stamp of the file that defines the cached
function, so a compiled helper or a constant imported from another module could change there
and leave a stale kernel in the cache (``tests/test_planner_kernel.py`` checks this). The
numpy specifications of those helpers (:mod:`planner.fastexp`, :mod:`planner.stream`) import
their constants from here.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

# How the kernel is compiled. It allocates nothing, so it runs without numba's reference
# counting (``_nrt=False``): with it, every array handed from one function to another costs
# atomic counter updates, about half of a step's time. The helpers are inlined into
# train_run for the same reason, and ``error_model="numpy"`` spares the division-by-zero
# checks (no divisor here can be zero: n^decay >= 1).
_compiled = njit(cache=True, _nrt=False, error_model="numpy")
_inlined = njit(cache=True, _nrt=False, error_model="numpy", inline="always")

N_ACTIONS = 8
N_HEADINGS = N_ACTIONS + 1  # planner.model: full state = cell * 9 + heading
# Columns of a step's uniforms (planner.selection): explore?, exploit, uniform/fallback, tries.
U_EXPLORE, U_EXPLOIT, U_UNIFORM, U_TRIES = 0, 1, 2, 3
N_HEURISTIC = 3  # Alg. 1 offers three actions towards the goal

#: What :func:`train_run` returns: the run is finished, it paused after ``pause_steps`` moves,
#: or ``starts`` ran out.
DONE, PAUSED, NEED_STARTS = 0, 1, 2

#: ``stop_rule`` codes, in the order of PlannerConfig's choices. ``none`` (a fixed budget) tracks
#: the greedy path as ``path`` does, for progress, but never stops a run before its last episode.
STOP_RULES = ("path", "path_values", "return", "none")
RULE_PATH, RULE_PATH_VALUES, RULE_RETURN, RULE_NONE = 0, 1, 2, 3

#: The state of a run between two calls of :func:`train_run` (one record).
CARRY = np.dtype(
    [
        ("episode", np.int64),  # 1-based episode under way
        ("state", np.int64),  # full state; -1 before the episode has drawn its start
        ("steps", np.int64),  # moves made in this episode
        ("total_steps", np.int64),
        ("start_row", np.int64),  # next unused entry of ``starts``
        ("pending", np.bool_),  # SARSA: a transition waiting for its next action
        ("pending_obs", np.int64),
        ("pending_action", np.int64),
        ("pending_reward", np.float64),
        # The convergence tracker (planner.train.ConvergenceTracker).
        ("count", np.int64),
        ("since_episode", np.int64),
        ("tracked_length", np.int64),  # cells of the tracked path in ``tracked``, -1 for none
        ("has_reference", np.bool_),
        ("reference_return", np.float64),
        # The outcome, once DONE.
        ("converged", np.bool_),
        ("path_length", np.int64),  # full states of the last greedy path in ``path``, -1 for none
    ],
    align=True,
)


# --- The run's uniform stream (planner.stream): numpy's PCG64, read in place. ---

#: Columns of a jump table (planner.stream.jumps): the map ``s <- A s + B`` as 64-bit halves.
A_HI, A_LO, B_HI, B_LO = 0, 1, 2, 3


@intrinsic
def _affine(typingctx, s_hi, s_lo, a_hi, a_lo, b_hi, b_lo):
    """(A s + B) mod 2^128 of 64-bit halves, as LLVM's 128-bit integers (numba has none)."""
    u64 = types.uint64
    if not all(arg == u64 for arg in (s_hi, s_lo, a_hi, a_lo, b_hi, b_lo)):
        return None
    pair = types.UniTuple(u64, 2)

    def codegen(context, builder, signature, args):
        wide = ir.IntType(128)

        def join(hi, lo):
            return builder.or_(
                builder.shl(builder.zext(hi, wide), ir.Constant(wide, 64)), builder.zext(lo, wide)
            )

        s, a, b = join(*args[0:2]), join(*args[2:4]), join(*args[4:6])
        out = builder.add(builder.mul(a, s), b)
        hi = builder.trunc(builder.lshr(out, ir.Constant(wide, 64)), ir.IntType(64))
        lo = builder.trunc(out, ir.IntType(64))
        return context.make_tuple(builder, pair, (hi, lo))

    return pair(u64, u64, u64, u64, u64, u64), codegen


@intrinsic
def _output(typingctx, hi, lo):
    """PCG64's number from a state (pcg_output_xsl_rr_128_64: the halves' xor, rotated right
    by the top 6 bits) as numpy's double: its top 53 bits times 2^-53."""
    if hi != types.uint64 or lo != types.uint64:
        return None

    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        high, low = args
        mixed = builder.xor(high, low)
        rotation = builder.lshr(high, ir.Constant(i64, 58))
        fshr = builder.module.declare_intrinsic("llvm.fshr", [i64], ir.FunctionType(i64, [i64, i64, i64]))
        bits = builder.call(fshr, [mixed, mixed, rotation])  # a rotation: both halves the same
        top = builder.uitofp(builder.lshr(bits, ir.Constant(i64, 11)), ir.DoubleType())
        return builder.fmul(top, ir.Constant(ir.DoubleType(), 1.0 / 9007199254740992.0))

    return types.float64(types.uint64, types.uint64), codegen


@_inlined
def uniform(row_hi, row_lo, table, column):
    """The number in ``column`` of the row whose stream state is ``row`` (before its first)."""
    hi, lo = _affine(
        row_hi, row_lo, table[column, A_HI], table[column, A_LO], table[column, B_HI], table[column, B_LO]
    )
    return _output(hi, lo)


@_inlined
def next_row(row_hi, row_lo, table):
    """The stream state before the next row's first number (the table's last map)."""
    last = table.shape[0] - 1
    return _affine(row_hi, row_lo, table[last, A_HI], table[last, A_LO], table[last, B_HI], table[last, B_LO])


@njit(cache=True)
def stream_rows(row_hi, row_lo, table, n_rows, out):
    """``out[:n_rows]`` = the next ``n_rows`` rows (the tests compare them with numpy's)."""
    for r in range(n_rows):
        for c in range(table.shape[0]):
            out[r, c] = uniform(row_hi, row_lo, table, c)
        row_hi, row_lo = next_row(row_hi, row_lo, table)
    return row_hi, row_lo


# --- Eq. 4's exponential (planner.fastexp): the compiled twin of fastexp.weights. ---

#: scale = SCALE_NUMERATOR / tau turns d into z = d / (tau ln 2).
SCALE_NUMERATOR = math.log2(math.e)
_ROUND = 1.5 * 2.0**52  # (z + _ROUND) - _ROUND is z rounded to an integer, for |z| < 2^51
Z_MIN = -1022.0  # 2^Z_MIN is the least normal double
_Z_FLOOR = Z_MIN - 1.0  # z is clamped here first, so that k stays an int64 and its bits valid
_EXPONENT_BIAS = 1023
_MANTISSA_BITS = 52
_LN2 = math.log(2.0)
#: P(f) = C0 + C1 f + ... + C13 f^13, the Taylor polynomial of 2^f: C_n = ln(2)^n / n!.
C0, C1, C2, C3, C4, C5, C6, C7, C8, C9, C10, C11, C12, C13 = (_LN2**n / math.factorial(n) for n in range(14))


@intrinsic
def _as_float(typingctx, bits):
    """The double whose bits are ``bits`` (numpy's ``.view(np.float64)`` of an int64)."""
    if bits != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@_inlined
def weight(d, scale):
    """exp(d / tau) of one ``d <= 0``: :func:`planner.fastexp.weights`, operation for operation."""
    z = max(d * scale, _Z_FLOOR)
    rounded = (z + _ROUND) - _ROUND
    f = z - rounded
    f2 = f * f
    f4 = f2 * f2
    f8 = f4 * f4
    low = ((C0 + C1 * f) + (C2 + C3 * f) * f2) + ((C4 + C5 * f) + (C6 + C7 * f) * f2) * f4
    high = ((C8 + C9 * f) + (C10 + C11 * f) * f2) + (C12 + C13 * f) * f4
    p = low + high * f8
    power = _as_float((np.int64(rounded) + _EXPONENT_BIAS) << _MANTISSA_BITS)
    return p * power if z >= Z_MIN else 0.0


def new_carry() -> np.ndarray:
    """The carry of a run that has not started: episode 1, its start not drawn yet."""
    return _NEW_CARRY.copy().view(CARRY)  # (a copy of the bytes: a record copy is slower)


_NEW_CARRY = np.zeros(1, dtype=CARRY)
_NEW_CARRY[["episode", "state", "tracked_length", "path_length"]] = (1, -1, -1, -1)
_NEW_CARRY = _NEW_CARRY.view(np.uint8)


@_inlined
def nth_true(mask, row, u):
    """The index of a uniformly chosen True entry of ``mask[row]`` (0 if there is none, as
    numpy's argmax of an all-False row)."""
    count = 0
    for a in range(mask.shape[1]):
        count += mask[row, a]
    rank = math.floor(u * count)
    seen = 0
    for a in range(mask.shape[1]):
        seen += mask[row, a]
        if seen > rank:
            return a
    return 0


# For an 8-bit set of actions: its lowest member, and its size.
LOWEST_ACTION = np.array(
    [(m & -m).bit_length() - 1 if m else 0 for m in range(1 << N_ACTIONS)], dtype=np.int64
)
SET_SIZE = np.array([bin(m).count("1") for m in range(1 << N_ACTIONS)], dtype=np.int64)


@_inlined
def row_max(q, obs):
    """max_a q[obs, a], as a tree (three comparisons deep rather than seven)."""
    return max(
        max(max(q[obs, 0], q[obs, 1]), max(q[obs, 2], q[obs, 3])),
        max(max(q[obs, 4], q[obs, 5]), max(q[obs, 6], q[obs, 7])),
    )


@_inlined
def known_row_max(q, obs, known_obs, known_best):
    """:func:`row_max`, unless the caller knows it already: ``known_best`` is the maximum of row
    ``known_obs`` (-1: no row is known)."""
    return known_best if obs == known_obs else row_max(q, obs)


@_inlined
def tied_best(q, obs, best):
    """The actions of ``q[obs]``'s maximum ``best``, as a bit set (bit a for action a)."""
    ties = 0
    for a in range(N_ACTIONS):
        ties |= (q[obs, a] == best) << a
    return ties


@_inlined
def nth_tied(ties, u):
    """The ``floor(u * n)``-th (from 0) of the ``n`` actions in the bit set ``ties``, in order."""
    for _ in range(math.floor(u * SET_SIZE[ties])):
        ties &= ties - 1  # drop the lowest tied action
    return LOWEST_ACTION[ties]


@_inlined
def greedy_random_ties(q, obs, best, row_hi, row_lo, table):
    """argmax of ``q[obs]``, a tie broken uniformly with the row's ``U_EXPLOIT`` number ``u``:
    the ``floor(u * ties)``-th of the tied actions in order (planner.selection.greedy_random_ties).
    The ties are kept as a bit set; the usual case of one best action needs no number (floor(u)
    is 0 for u < 1) and no branch."""
    ties = tied_best(q, obs, best)
    if ties & (ties - 1) != 0:
        return nth_tied(ties, uniform(row_hi, row_lo, table, U_EXPLOIT))
    return LOWEST_ACTION[ties]


@_inlined
def sample_boltzmann(q, obs, best, scale, u, cumulative):
    """Eq. 4: one action drawn from exp(Q(s, a) / tau) by inverting the cumulative weights with
    ``u``; ``best`` is the row's maximum, ``scale`` :func:`planner.fastexp.temperature_scale`
    of tau, ``cumulative`` [8] scratch space. The weights have a loop of their own, which the compiler vectorises (the row is copied
    first, so that the loop reads what it writes and nothing else); the running sum keeps the
    specification's order."""
    for a in range(N_ACTIONS):
        cumulative[a] = q[obs, a]
    for a in range(N_ACTIONS):
        cumulative[a] = weight(cumulative[a] - best, scale)
    total = 0.0
    for a in range(N_ACTIONS):
        total += cumulative[a]
        cumulative[a] = total
    threshold = u * total
    below = 0
    for a in range(N_ACTIONS):
        below += cumulative[a] <= threshold
    return min(below, N_ACTIONS - 1)


@_inlined
def improved_random_exploration(heuristic, legal, cell, row_hi, row_lo, table, tries):
    """Alg. 2: the first of ``tries`` heuristic (Alg. 1) draws that moves the robot, else a
    uniform legal move (Alg. 2's "draw from all eight until it moves")."""
    for t in range(tries):
        u = uniform(row_hi, row_lo, table, U_TRIES + t)
        index = min(math.floor(u * N_HEURISTIC), N_HEURISTIC - 1)
        action = heuristic[cell, index]
        if legal[cell, action]:
            return action
    return nth_true(legal, cell, uniform(row_hi, row_lo, table, U_UNIFORM))


@_inlined
def select_action(
    q,
    obs,
    row_hi,
    row_lo,
    table,
    epsilon,
    scale,
    improved,
    heuristic,
    legal,
    cell,
    tries,
    cumulative,
    known_obs,
    known_best,
):
    """Alg. 3 (``improved``) or epsilon-greedy, as :func:`planner.selection.select_actions`,
    with the uniforms of the row whose stream state is ``row`` (only those it reads);
    ``known_obs`` and ``known_best`` as :func:`known_row_max`."""
    if uniform(row_hi, row_lo, table, U_EXPLORE) < epsilon:
        if improved:
            return improved_random_exploration(heuristic, legal, cell, row_hi, row_lo, table, tries)
        return min(math.floor(uniform(row_hi, row_lo, table, U_UNIFORM) * N_ACTIONS), N_ACTIONS - 1)
    if improved:
        best = known_row_max(q, obs, known_obs, known_best)
        return sample_boltzmann(q, obs, best, scale, uniform(row_hi, row_lo, table, U_EXPLOIT), cumulative)
    return greedy_random_ties(q, obs, known_row_max(q, obs, known_obs, known_best), row_hi, row_lo, table)


@_inlined
def greedy_full_path(q, obs_of_full, next_full, is_goal, start, path, visited):
    """The greedy path from ``start`` (ties to the lowest action) into ``path``; its length, or
    -1 if it collides or revisits a state (:func:`planner.train.greedy_full_path`).
    ``visited`` [n_full] must be all False, and is left so."""
    path[0] = start
    visited[start] = True
    length = 1
    reached = True
    full = start
    while not is_goal[full]:
        obs = obs_of_full[full]
        action = 0
        for a in range(1, N_ACTIONS):
            if q[obs, a] > q[obs, action]:
                action = a
        full = next_full[full, action]
        if visited[full]:
            reached = False
            break
        visited[full] = True
        path[length] = full
        length += 1
    for i in range(length):
        visited[path[i]] = False
    return length if reached else -1


@_inlined
def discounted_return(reward, next_full, path, length, gamma):
    """sum_t gamma^t r_t along ``path[:length]`` (:func:`planner.train.discounted_return`)."""
    total = 0.0
    discount = 1.0
    for i in range(length - 1):
        here, there = path[i], path[i + 1]
        for a in range(N_ACTIONS):
            if next_full[here, a] == there:
                total += discount * reward[here, a]
                break
        discount *= gamma
    return total


@_inlined
def step_size(alpha, decay, n_updates):
    """alpha / n^decay, the step of a pair's n-th update (:func:`planner.updates.step_size`).
    n^0 is 1 for every n, so a constant step (the paper's) needs no call of pow."""
    return alpha if decay == 0.0 else alpha / math.pow(n_updates, decay)


@_inlined
def _same_cells(tracked, tracked_length, path, length):
    if tracked_length != length:
        return False
    for i in range(length):
        if tracked[i] != path[i] // N_HEADINGS:
            return False
    return True


@_inlined
def _rows_settled(q, obs_of_full, path, length, reference_rows, tolerance):
    for i in range(length):
        obs = obs_of_full[path[i]]
        for a in range(N_ACTIONS):
            if not (abs(q[obs, a] - reference_rows[i, a]) <= tolerance):
                return False
    return True


@_inlined
def _retested(updates, obs_of_full, legal, path, length, reference_counts):
    """Every legal move at every path state but the goal updated again since the window began
    (:meth:`planner.train.ConvergenceTracker.update`'s ``tested``)."""
    for i in range(length - 1):
        obs = obs_of_full[path[i]]
        cell = path[i] // N_HEADINGS
        for a in range(N_ACTIONS):
            if legal[cell, a] and updates[obs, a] - reference_counts[i, a] < 1:
                return False
    return True


@_compiled
def train_run(
    next_full,
    is_goal,
    reward,
    obs_of_full,
    legal,
    heuristic,
    start_full,
    improved,
    sarsa,
    alpha,
    alpha_decay,
    gamma,
    heuristic_tries,
    max_steps,
    max_episodes,
    epsilon,
    scale,
    stop_rule,
    window,
    tolerance,
    table,
    stream_row,
    pause_steps,
    starts,
    q,
    updates,
    carry,
    curve,
    returns,
    path,
    tracked,
    reference_rows,
    reference_counts,
    visited,
    cumulative,
):
    """Train one run until it is DONE, has made ``pause_steps`` moves in this call (PAUSED), or
    ``starts`` runs out (NEED_STARTS: refill it from the entry 0); then call again with the
    same other arrays to go on.

    The world: ``next_full`` [F, 8], ``is_goal`` [F], ``reward`` [F, 8] (the learner's reward),
    ``obs_of_full`` [F], ``legal`` [C, 8], ``heuristic`` [C, 3], ``start_full``. The learner:
    ``improved`` (Alg. 3 rather than epsilon-greedy), ``sarsa`` (rather than Q-learning), the
    step size, ``epsilon`` and Eq. 4's ``scale`` (:func:`planner.fastexp.temperature_scale`
    of tau) [max_episodes] by episode, and the stop rule (a
    :data:`STOP_RULES` code). The uniforms: ``table`` (:func:`planner.stream.jumps` of the
    run's stream, one map per column of a step's row) and ``stream_row`` [2] (uint64, updated
    in place: the stream's state before the next step's row, its high and low halves). Updated in place: ``q`` [n_obs, 8], ``updates`` (per pair),
    ``carry`` (:data:`CARRY`), ``curve`` [max_episodes] (moves per episode), ``returns``
    [max_episodes] (the discounted return of the greedy path after each episode under the
    learner's reward, NaN where it does not reach the goal: the oracle's input,
    :mod:`planner.oracle`), ``path`` [F] (the greedy path of the last episode). Scratch: ``tracked`` [F], ``reference_rows`` [F, 8],
    ``reference_counts`` [F, 8] (int64), ``visited`` [F] (all False), ``cumulative`` [8].
    """
    run = carry[0]
    episode = run.episode
    state = run.state
    steps = run.steps
    total_steps = run.total_steps
    row_hi = stream_row[0]
    row_lo = stream_row[1]
    paused_at = total_steps + pause_steps
    start_row = run.start_row
    pending = run.pending
    pending_obs = run.pending_obs
    pending_action = run.pending_action
    pending_reward = run.pending_reward
    known_obs, known_best = -1, 0.0  # a row's maximum the last update found (known_row_max)
    status = DONE
    while True:
        if state < 0:  # a new episode: no SARSA transition carries over
            if start_row == starts.shape[0]:
                status = NEED_STARTS
                break
            state = starts[start_row]
            start_row += 1
            steps = 0
            pending = False
        if total_steps == paused_at:
            status = PAUSED
            break
        obs = obs_of_full[state]
        cell = state // N_HEADINGS
        action = select_action(
            q,
            obs,
            row_hi,
            row_lo,
            table,
            epsilon[episode - 1],
            scale[episode - 1],
            improved,
            heuristic,
            legal,
            cell,
            heuristic_tries,
            cumulative,
            known_obs,
            known_best,
        )
        row_hi, row_lo = next_row(row_hi, row_lo, table)
        if pending:  # SARSA: the pending transition's target needs the action just chosen
            target = pending_reward + gamma * q[obs, action]
            updates[pending_obs, pending_action] += 1
            rate = step_size(alpha, alpha_decay, updates[pending_obs, pending_action])
            q[pending_obs, pending_action] = q[pending_obs, pending_action] + rate * (
                target - q[pending_obs, pending_action]
            )
            if pending_obs == known_obs:
                known_obs = -1
            pending = False
        nxt = next_full[state, action]
        r = reward[state, action]
        done = is_goal[nxt]
        if sarsa and not done:
            pending = True
            pending_obs, pending_action, pending_reward = obs, action, r
        else:  # Eq. 1, without the bootstrap from the goal
            next_obs = obs_of_full[nxt]
            best = row_max(q, next_obs)
            target = r + (0.0 if done else gamma * best)
            updates[obs, action] += 1
            rate = step_size(alpha, alpha_decay, updates[obs, action])
            q[obs, action] = q[obs, action] + rate * (target - q[obs, action])
            # The next step chooses at next_obs: its maximum is known, unless this update
            # changed its row.
            known_obs, known_best = (next_obs, best) if next_obs != obs else (-1, 0.0)
        state = nxt
        steps += 1
        total_steps += 1
        if not (done or steps >= max_steps):
            continue

        # The episode is over: trace the greedy path and let the stop rule judge it.
        curve[episode - 1] = steps
        length = greedy_full_path(q, obs_of_full, next_full, is_goal, start_full, path, visited)
        found = length >= 0
        value = discounted_return(reward, next_full, path, length, gamma) if found else 0.0
        returns[episode - 1] = value if found else np.nan
        if stop_rule == RULE_RETURN:
            same = found and run.has_reference and abs(value - run.reference_return) <= tolerance
            if not same:
                run.has_reference = found
                run.reference_return = value
        else:
            same = found and _same_cells(tracked, run.tracked_length, path, length)
            if same and stop_rule == RULE_PATH_VALUES:
                same = _rows_settled(q, obs_of_full, path, length, reference_rows, tolerance)
            if not same:
                run.tracked_length = length
                for i in range(length):
                    tracked[i] = path[i] // N_HEADINGS
                    if stop_rule == RULE_PATH_VALUES:
                        obs = obs_of_full[path[i]]
                        for a in range(N_ACTIONS):
                            reference_rows[i, a] = q[obs, a]
                            reference_counts[i, a] = updates[obs, a]
        if same:
            run.count += 1
        else:
            run.since_episode = episode
            run.count = 1 if found else 0
        converged = run.count >= window and stop_rule != RULE_NONE
        if converged and stop_rule == RULE_PATH_VALUES:
            converged = _retested(updates, obs_of_full, legal, path, length, reference_counts)
        if converged or episode == max_episodes:
            run.converged = converged
            run.path_length = length
            status = DONE
            break
        episode += 1
        state = -1

    run.episode = episode
    run.state = state
    run.steps = steps
    run.total_steps = total_steps
    stream_row[0] = row_hi
    stream_row[1] = row_lo
    run.start_row = start_row
    run.pending = pending
    run.pending_obs = pending_obs
    run.pending_action = pending_action
    run.pending_reward = pending_reward
    return status


def warm_up() -> None:
    """Compile :func:`train_run` (or load it from numba's cache) for the argument types that
    :mod:`planner.train` passes, by training a two-cell corridor for a few steps."""
    n_full = 2 * N_HEADINGS
    start, right = N_ACTIONS, 2  # cell 0 without a heading; the move towards cell 1
    next_full = np.repeat(np.arange(n_full, dtype=np.int64)[:, None], N_ACTIONS, axis=1)
    next_full[:N_HEADINGS, right] = N_HEADINGS + right
    legal = np.zeros((2, N_ACTIONS), dtype=np.bool_)
    legal[0, right] = True
    from iqlsim.planner import stream  # (it imports this module's constants)

    q = np.zeros((2, N_ACTIONS))
    row_hi, row_lo, increment = stream.stream_start(0)
    train_run(
        next_full,
        np.arange(n_full) >= N_HEADINGS,
        np.zeros((n_full, N_ACTIONS)),
        np.arange(n_full, dtype=np.int64) // N_HEADINGS,
        legal,
        np.ones((2, N_HEURISTIC), dtype=np.int64),
        start,
        True,
        False,
        0.5,
        0.0,
        0.9,
        3,
        10,
        2,
        np.full(2, 0.5),
        np.full(2, 1.0),
        STOP_RULES.index("path_values"),
        1,
        0.05,
        stream.jumps(increment, U_TRIES + 3),
        np.array([row_hi, row_lo]),
        10,
        np.full(2, start, dtype=np.int64),
        q,
        np.zeros(q.shape, dtype=np.int64),
        new_carry(),
        np.zeros(2, dtype=np.int64),
        np.zeros(2),
        np.zeros(n_full, dtype=np.int64),
        np.zeros(n_full, dtype=np.int64),
        np.zeros((n_full, N_ACTIONS)),
        np.zeros((n_full, N_ACTIONS), dtype=np.int64),
        np.zeros(n_full, dtype=np.bool_),
        np.zeros(N_ACTIONS),
    )
