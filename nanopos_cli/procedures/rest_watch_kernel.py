"""The rest watch of procedures/rest_watch.py compiled (numba) for the simulator: its no-drive
holds, each fine-captured as the simulator's ``hold_force(0.0, CHUNK_S, dt)`` does it
(backends/drive_loops.capture_rows, with the sensor's block reads before and after), and after
each the look of control/rest_fit.py, in one call until the look decides or the watch's time is
up.  A positioning run on the paper stage watches some 20 holds; in Python each cost about
35 us between its compiled parts.

The simulator runs it (``SimStage.hold_loop``, which passes the plant's and the sensor's state
first) and it hands back to Python (ENDED False) where a hold would need the sensor's next noise
buffer or more room than it was given: the Python watch takes that hold, so the random stream
and every number stay those of the Python holds (tests/test_rest_watch.py).
"""

from __future__ import annotations

from nanopos_cli.backends.drive_loops import capture_rows
from nanopos_cli.backends.p_loop import TRAVEL
from nanopos_cli.control.rest_fit import READ_ON, look
from nanopos_cli.physics.jit import njit
from nanopos_cli.physics.kernel import S_T, S_V_LAST, S_XS, quantised_stats


@njit(cache=True, refcounts=False)
def _block(true_m, buf, bi, n, noisy, q):
    """The sensor's ``block`` mean of n readings (no drift; with noise, q > 0); returns it and
    the next noise index."""
    if noisy:
        return quantised_stats(buf[bi:bi + n], true_m, q)[0], bi + n
    return round(true_m / q) * q if q > 0 else true_m, bi


@njit(cache=True, refcounts=False)
def watch(S, z, P, k, d, d_in, W, FR, PH, KN, lo_m, hi_m, buf, bi, noisy, q, reads,
          f_per_A, R, ke_g,
          chunk_s, dt, t_stop, pulse_end, t, x, n, ny, skip, rec, ends, shape_tau, shape,
          reading_sd, k_sigma, work, patience, max_s, target, tolerance, guard,
          plan_precision):
    """Holds of ``chunk_s`` (rows of rec[c]: time, reading, true position, force, current,
    voltage; ends[c]: the block reads before and after) with the readings appended to t (from
    the model's stop ``t_stop``) and x after the first n, each followed by rest_fit.look.
    Returns (status: 0 or TRAVEL, the noise index, ENDED (decided or ``max_s`` after the
    pulse's end), the readings n, how many of them have their y in work[0] (look's ny), the
    holds done, the skip, then look's decision, rest, now,
    standard error, readings fitted and consistency, and the time since the pulse's end)."""
    n_chunk = rec.shape[2]
    c = 0
    code, rest, now, se, m, consistent, elapsed = READ_ON, 0.0, 0.0, 0.0, 0, False, 0.0
    while True:
        if c >= rec.shape[0] or n + n_chunk > t.size or n + n_chunk > work.shape[1] or \
                (noisy and bi + 2 * reads + n_chunk > buf.size):
            return 0, bi, False, n, ny, c, skip, code, rest, now, se, m, consistent, elapsed
        rows = rec[c]
        ends[c, 0], bi = _block(S[S_XS], buf, bi, reads, noisy, q)
        done, status, _read = capture_rows(S, z, P, k, d, d_in, W, FR, PH, KN, 0.0, S[S_T], dt,
                                           chunk_s, float("inf"), lo_m, hi_m, buf, bi, noisy,
                                           q, rows)
        if noisy:
            bi += done
        if status != 0:
            return TRAVEL, bi, True, n, ny, c, skip, code, rest, now, se, m, consistent, elapsed
        i = 0.0 / f_per_A
        v = R * i + ke_g * S[S_V_LAST]
        for j in range(n_chunk):
            rows[3, j], rows[4, j], rows[5, j] = 0.0, i, v
            t[n + j] = rows[0, j] - t_stop
            x[n + j] = rows[1, j]
        n += n_chunk
        ends[c, 1], bi = _block(S[S_XS], buf, bi, reads, noisy, q)
        c += 1
        elapsed = S[S_T] - pulse_end
        code, rest, now, se, m, consistent, skip, ny = look(
            shape_tau, shape, t, x, n, ny, skip, reading_sd, k_sigma, work, elapsed, patience,
            max_s, target, tolerance, guard, plan_precision)
        if code != READ_ON or elapsed >= max_s:
            return 0, bi, True, n, ny, c, skip, code, rest, now, se, m, consistent, elapsed
