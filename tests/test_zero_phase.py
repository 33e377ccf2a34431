"""The island-wise zero-phase filter (estimators/inverse_dynamics.py): a column that is zero over
long stretches, filtered island by island, is the column filtered whole, to within the
recursion's own rounding (filtfilt is linear; a response cut where it has decayed by 1e-200)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from nanopos_cli.estimators.inverse_dynamics import zero_phase_filter, zero_phase_filter_islands

B, A = signal.butter(4, 20.0 / 500.0)        # diagnose's filter: 20 Hz at 1 kHz
N = 40000


@settings(max_examples=25, deadline=None)
@given(islands=st.lists(st.tuples(st.integers(0, N - 1), st.integers(1, 3000)), min_size=1,
                        max_size=4),
       seed=st.integers(0, 2 ** 16))
def test_islands_filter_as_the_whole_column(islands, seed):
    rng = np.random.default_rng(seed)
    x = np.zeros(N)
    for start, width in islands:          # anywhere, the record's ends included
        stop = min(start + width, N)
        x[start:stop] = rng.normal(size=stop - start)
    whole = zero_phase_filter(B, A, x)
    parts = zero_phase_filter_islands(B, A, x)
    assert np.max(np.abs(parts - whole)) <= 1e-10 * np.max(np.abs(whole))


def test_a_column_without_zero_stretches_is_filtered_whole():
    x = np.sin(np.arange(N) / 300.0) + 0.1
    assert np.array_equal(zero_phase_filter_islands(B, A, x), zero_phase_filter(B, A, x))
    assert not np.any(zero_phase_filter_islands(B, A, np.zeros(N)))


def test_the_zero_stretches_hold_no_subnormal_numbers():
    """The reason for it: whole, the decaying response reaches the subnormal floats (about 20
    times slower on the CPU, in this filter and in every product with the column after it)."""
    x = np.zeros(N)
    x[10000:11000] = np.hanning(1000)
    tiny = np.finfo(float).tiny
    whole = zero_phase_filter(B, A, x)
    parts = zero_phase_filter_islands(B, A, x)
    assert np.any((whole != 0) & (np.abs(whole) < tiny))
    assert not np.any((parts != 0) & (np.abs(parts) < tiny))


@settings(max_examples=15, deadline=None)
@given(islands=st.lists(st.tuples(st.integers(0, N - 1), st.integers(1, 3000)), min_size=0,
                        max_size=4),
       dense=st.booleans(), seed=st.integers(0, 2 ** 16))
def test_the_compiled_filter_is_scipys_to_the_bit(islands, dense, seed):
    """estimators/zero_phase.py: many columns at once, compiled, the same numbers as scipy's
    filtfilt column by column (whole, and island by island)."""
    from nanopos_cli.estimators.inverse_dynamics import tail_samples
    from nanopos_cli.estimators.zero_phase import filter_columns
    rng = np.random.default_rng(seed)
    X = np.zeros((N, 3))
    for start, width in islands:
        stop = min(start + width, N)
        X[start:stop, 0] = rng.normal(size=stop - start)
    X[:, 1] = rng.normal(size=N) if dense else X[::-1, 0]
    X[: N // 3, 2] = 1.0                  # a step that touches the record's start
    ref = np.column_stack([zero_phase_filter_islands(B, A, X[:, j]) for j in range(3)])
    assert np.array_equal(filter_columns(B, A, X, tail_samples(A)), ref)
    whole = np.column_stack([zero_phase_filter(B, A, X[:, j]) for j in range(3)])
    assert np.array_equal(filter_columns(B, A, X, 0), whole)
