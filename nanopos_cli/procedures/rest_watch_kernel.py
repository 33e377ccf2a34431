"""The rest watch of procedures/rest_watch.py compiled (numba) for the simulator: its no-drive
holds, each fine-captured as the simulator's ``hold_force(0.0, CHUNK_S, dt)`` does it
(backends/drive_loops.capture_rows, with the sensor's block reads before and after), and after
each the look of control/rest_fit.py, in one call until the look decides or the watch's time is
up.  A positioning run on the paper stage watches some 20 holds; in Python each cost about
35 us between its compiled parts.

The simulator runs it (``SimStage.hold_loop``, which passes the plant's and the sensor's state
first).  Where a hold needs the sensor's next noise buffer it reads on from the next one drawn
ahead, as the sensor's refill would; where none is drawn, or its records are full, it hands
back to Python (ENDED False) before the hold: the Python watch takes it.  The random stream
and every number stay those of the Python holds (tests/test_rest_watch.py).
"""

from __future__ import annotations

from nanopos_cli.backends.drive_loops import capture_rows
from nanopos_cli.backends.p_loop import TRAVEL
from nanopos_cli.backends.p_loop_kernel import reading
from nanopos_cli.control.rest_fit import READ_ON, look
from nanopos_cli.physics.jit import njit
from nanopos_cli.physics.kernel import S_T, S_V_LAST, S_XS, quantised_stats
from nanopos_cli.physics.sensor import BUFFER


@njit(cache=True, refcounts=False)
def block_mean(true_m, buf, bi, n, noisy, q):
    """The sensor's ``block`` mean of n readings (no drift; with noise, q > 0); returns it and
    the next noise index."""
    if noisy:
        return quantised_stats(buf[bi:bi + n], true_m, q)[0], bi + n
    return round(true_m / q) * q if q > 0 else true_m, bi


@njit(cache=True, refcounts=False, inline="always")
def next_buffer(N):
    """Move the noise state N (physics/sensor.py ``ahead``: the current buffer's start, size,
    next index, the buffers drawn after it) to the next buffer drawn, from its start, as the
    sensor's refill does; False where none is drawn."""
    if N[3] == 0:
        return False
    N[0], N[1], N[2], N[3] = N[0] + N[1], BUFFER, 0, N[3] - 1
    return True


@njit(cache=True, refcounts=False, inline="always")
def room(N, n, noisy):
    """Make the noise state N hold n more values (``next_buffer`` where the current one
    cannot); False where none is drawn."""
    if not noisy or N[2] + n <= N[1]:
        return True
    return next_buffer(N)


@njit(cache=True, refcounts=False)
def watch(S, z, P, k, d, d_in, W, FR, PH, KN, lo_m, hi_m, noise, N, noisy, q, reads,
          f_per_A, R, ke_g,
          chunk_s, dt, t_stop, pulse_end, t, x, n, ny, skip, rec, ends, shape_tau, shape,
          reading_sd, k_sigma, work, acc, patience, max_s, target, tolerance, guard,
          plan_precision):
    """Holds of ``chunk_s`` (rows of rec[c]: time, reading, true position, force, current,
    voltage; ends[c]: the block reads before and after) with the readings appended to t (from
    the model's stop ``t_stop``) and x after the first n, each followed by rest_fit.look
    (its ``work`` and ``acc`` kept between looks).
    The noise: ``noise[N[0]:N[0] + N[1]]`` from index N[2], and N[3] more buffers after it
    (N is updated).  Returns (status: 0 or TRAVEL, ENDED (decided or ``max_s`` after the
    pulse's end), the readings n, how many of them have their y in work[0] (look's ny), the
    holds done, the skip, then look's decision, rest, now, standard error, readings fitted
    and consistency, and the time since the pulse's end)."""
    n_chunk = rec.shape[2]
    c = 0
    code, rest, now, se, m, consistent, elapsed = READ_ON, 0.0, 0.0, 0.0, 0, False, 0.0
    while True:
        if c >= rec.shape[0] or n + n_chunk > t.size or n + n_chunk > work.shape[1] or \
                (noisy and N[2] + 2 * reads + n_chunk > N[1] and N[3] == 0):
            return 0, False, n, ny, c, skip, code, rest, now, se, m, consistent, elapsed
        rows = rec[c]
        room(N, reads, noisy)
        ends[c, 0], N[2] = block_mean(S[S_XS], noise[N[0]:N[0] + N[1]], N[2], reads, noisy, q)
        done, status, read = capture_rows(S, z, P, k, d, d_in, W, FR, PH, KN, 0.0, S[S_T], dt,
                                          chunk_s, float("inf"), lo_m, hi_m,
                                          noise[N[0]:N[0] + N[1]], N[2], noisy, q, rows)
        if not read:                    # (noisy) the readings from the next buffer
            room(N, done, noisy)
            bi = N[2]
            for j in range(done):
                rows[1, j], bi = reading(rows[2, j], noise[N[0]:N[0] + N[1]], bi, noisy, q)
            N[2] = bi
        elif noisy:
            N[2] += done
        if status != 0:
            return TRAVEL, True, n, ny, c, skip, code, rest, now, se, m, consistent, elapsed
        i = 0.0 / f_per_A
        v = R * i + ke_g * S[S_V_LAST]
        for j in range(n_chunk):
            rows[3, j], rows[4, j], rows[5, j] = 0.0, i, v
            t[n + j] = rows[0, j] - t_stop
            x[n + j] = rows[1, j]
        n += n_chunk
        room(N, reads, noisy)
        ends[c, 1], N[2] = block_mean(S[S_XS], noise[N[0]:N[0] + N[1]], N[2], reads, noisy, q)
        c += 1
        elapsed = S[S_T] - pulse_end
        code, rest, now, se, m, consistent, skip, ny = look(
            shape_tau, shape, t, x, n, ny, skip, reading_sd, k_sigma, work, acc, elapsed,
            patience, max_s, target, tolerance, guard, plan_precision)
        if code != READ_ON or elapsed >= max_s:
            return 0, True, n, ny, c, skip, code, rest, now, se, m, consistent, elapsed
