"""The processed record a diagnosis fits: the motion log filtered, the force paired with its
readings, the friction state, and the samples fitted (``prepare``); ``Signals`` carries them
and builds filtered columns (``project``)."""

from __future__ import annotations

import numpy as np

from nanopos_cli.errors import DataError
from nanopos_cli.estimators.inverse_dynamics import InverseDynamics, Processing, zero_phase_filter


class Signals:
    """Processed signals at full rate (``*_full``) and the decimated samples used for fits.

    Parallel filtering: the force went through the zero-phase filter, so every regressor
    (sign(v), sign(v) cos(2 pi x / P), a spring's x, a drift's t, ...) is computed at full
    rate, zero while the slide is stuck as the force was, and passed through the same filter
    before decimation (``project``); a and v come from the filtered position (zero while
    stuck already).
    """

    def __init__(self, t, q, v, a, f, idx, ba, v_stuck=0.0, v_state=None):
        self.t_full, self.q_full, self.v_full, self.a_full = t, q, v, a
        self.idx, self.ba = idx, ba
        # the velocity the friction depends on (sign(v), Stribeck, drag): less smoothed than
        # the one of the linear columns, so that a stop or a reversal is where it happened
        # (the non-linear columns are filtered afterwards, as the force is)
        self.v_state_full = v if v_state is None else v_state
        # friction state: +-1 while sliding, 0 while stuck (|v| below the threshold), so
        # the filtered friction columns do not carry the noise of sign(v) at rest
        self.v_stuck = v_stuck
        vs = self.v_state_full
        self.sgn_full = np.where(np.abs(vs) >= v_stuck, np.sign(vs), 0.0)
        self.q_raw_full = q
        self.lo, self.hi = 0, len(t)     # the stretch filtered (rows): all of it until crop()
        self.t, self.q, self.v, self.a, self.f = t[idx], q[idx], v[idx], a[idx], f[idx]

    def crop(self, pad: int) -> None:
        """Filter only the stretch that holds the fitted samples (and ``pad`` samples either
        side, many filter time constants): a long rest before or after costs nothing."""
        self.lo = max(0, int(self.idx.min()) - pad)
        self.hi = min(len(self.t_full), int(self.idx.max()) + pad + 1)

    def leave_out(self, spans_s, guard_s: float) -> None:
        """Drop the fitted samples within each (start, end) span of time, widened by
        ``guard_s`` on both sides (the zero-phase filter smears both ways)."""
        drop = np.zeros(len(self.idx), bool)
        for t0, t1 in spans_s:
            drop |= (self.t >= t0 - guard_s) & (self.t <= t1 + guard_s)
        keep = ~drop
        self.idx = self.idx[keep]
        self.t, self.q, self.v, self.a, self.f = (x[keep] for x in (self.t, self.q, self.v,
                                                                     self.a, self.f))

    def win(self, x_full: np.ndarray) -> np.ndarray:
        """A full-rate signal over the stretch ``project`` filters (a view): columns built
        from it cost nothing for a long rest outside (a 600 s hold: 26 times fewer samples)."""
        return x_full[self.lo:self.hi]

    def project(self, cols_full: np.ndarray, filtered: bool = True) -> np.ndarray:
        """Columns at full rate (the whole record, or ``win``'s stretch of it), filtered as
        the force was, at the fitted samples.  As the force, a column is taken as zero while
        the slide is stuck before the filter (static friction holds what acts then)."""
        from nanopos_cli.estimators.inverse_dynamics import tail_samples
        from nanopos_cli.estimators.zero_phase import filter_columns
        c = np.asarray(cols_full, float)
        if c.ndim == 1:
            c = c[:, None]
        lo, hi = self.lo, self.hi
        if len(c) == len(self.t_full):
            c = c[lo:hi]
        elif len(c) != hi - lo:
            raise ValueError(f"{len(c)} rows: neither the record ({len(self.t_full)}) nor "
                             f"its filtered stretch ({hi - lo})")
        if filtered and self.ba is not None:
            b, a = self.ba
            moving = np.abs(self.sgn_full[lo:hi])
            masked = np.empty(c.shape, order="F")       # the filter's layout, in one pass
            np.multiply(c, moving[:, None], out=masked)
            c = filter_columns(b, a, masked, tail_samples(a))
        return np.ascontiguousarray(c[self.idx - lo])


BASE_NAMES = ("mass_kg", "viscous_Ns_per_m", "coulomb_friction_N", "offset_N")


def base_columns(s: Signals) -> np.ndarray:
    sg = s.project(s.sgn_full)[:, 0]
    # the offset acts while the slide moves (the force of a hold is not in the fitted force)
    moving = s.project(np.ones(s.hi - s.lo))[:, 0]
    return np.column_stack([s.a, s.v, sg, moving])


def force_at_readings(f) -> np.ndarray:
    """The force a reading's central differences see: a logged force is held over the sample
    that starts at its reading (zero-order hold), so the acceleration at reading k comes from
    the forces of samples k-1 and k; their mean is paired with reading k (the first is kept)."""
    f = np.asarray(f, float)
    out = f.copy()
    out[1:] = 0.5 * (f[1:] + f[:-1])
    return out


STOP_GUARD_SUPPORTS = 1.0    # within this many filter supports (1 / cut-off) of a stop: not fitted
STATE_CUTOFF_FACTOR = 5.0    # the friction state's velocity: 5x the cut-off (100 Hz at 20 Hz)


def state_velocity(q, h: float, processing: Processing) -> np.ndarray:
    """The velocity the friction state is taken from: the raw position through the same
    zero-phase Butterworth at 5x the cut-off (below 0.4 x the sample rate), differentiated
    centrally.  At the processing cut-off the filter smears a stop over tens of ms, and sign(v)
    then switches where the filtered speed crosses zero, not where the slide stopped.  The
    whole record (the caller drops the border)."""
    from scipy import signal
    fc = min(STATE_CUTOFF_FACTOR * processing.cutoff_Hz, 0.4 / h)
    b, a = signal.butter(processing.order, fc / (0.5 / h))
    return np.gradient(zero_phase_filter(b, a, np.asarray(q, float)), h)


def prepare(t, q, f, processing: Processing) -> Signals:
    """The record as the diagnosis fits it: filtered position and its derivatives, the force
    at the readings (filtered, without what static friction holds), the friction state, and
    the fitted samples (moving, away from every stop)."""
    est = InverseDynamics("symmetric", processing)
    fz = force_at_readings(f)
    b = processing.border
    fz_b = fz[b:len(fz) - b] if b else fz
    # the filtered force is built with the columns below (project), not here
    tt, qq, v, a, ff, h = est._signals(t, q, None if processing.filter_force else fz)
    thr = processing.min_speed_fraction * np.max(np.abs(v))
    # friction state: stuck below 0.2 % of the peak speed (samples below 2 % are not fitted,
    # but the filtered friction columns must carry the friction wherever the stage slides)
    v_stuck = 0.1 * thr
    vs = state_velocity(q, h, processing)
    vs = vs[b:len(vs) - b] if b else vs
    keep = np.abs(v) >= thr
    # samples within the filter's support of a standstill are not described by sign(v)
    # friction once the force is filtered: leave a guard of STOP_GUARD_SUPPORTS / cutoff
    # around every stop
    if processing.filter_force:
        guard = int(round(STOP_GUARD_SUPPORTS / (processing.cutoff_Hz * h)))
        stuck = (~keep).astype(float)
        near = np.convolve(stuck, np.ones(2 * guard + 1), mode="same") > 0
        keep &= ~near
    d = processing.decimate
    idx = np.flatnonzero(keep)[::d]
    if len(idx) < 200:
        raise DataError("too few moving samples for a diagnosis (need >= 200 after decimation)")
    sig = Signals(tt, qq, v, a, fz_b if ff is None else ff, idx,
                  est.filter_ba(h) if processing.filter_force else None,
                  v_stuck=v_stuck, v_state=vs)
    # the raw position over the same samples: non-linear functions of position are computed
    # from it and filtered once, as the force was
    q_raw = np.asarray(q, float)
    sig.q_raw_full = q_raw[b:len(q_raw) - b] if b else q_raw
    sig.support_s = 1.0 / processing.cutoff_Hz
    sig.crop(int(round(20 * sig.support_s / h)))
    f_raw = np.asarray(f, float)
    sig.f_raw_full = f_raw[b:len(f_raw) - b] if b else f_raw
    if processing.filter_force:
        # while the slide is stuck, static friction balances whatever the drive pushes (no
        # column describes it): the force is taken as zero there before the filter, as every
        # column is (``project``), so that a long hold (a reversal through a backlash gap)
        # does not smear into the sliding samples
        sig.f = sig.project(fz_b)[:, 0]
    return sig


def diagnosis_processing() -> Processing:
    """The default processing for diagnosis: as identify's default, without decimation (the
    candidates' position-periodic columns need every sample)."""
    import dataclasses
    return dataclasses.replace(Processing(), name="diagnose", decimate=1)
