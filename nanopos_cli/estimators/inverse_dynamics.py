"""Inverse dynamic identification by least squares (IDIM-LS) from motion logs.

Model on the slide axis:  force = M a + Fv v + Fc sign(v) + offset   ("symmetric"), or with
Fv, Fc per direction ("asymmetric", no offset, as published for EMPS), or with a Stribeck
term ("stribeck": + (Fs - Fc) exp(-(|v|/vs)^2) sign(v), vs by a 1-D search).

Processing (stated, settable):
* ``published``: the EMPS reference (Janot, Gautier, Brunot 2019): position filtered by a
  zero-phase 4th-order Butterworth at 100 Hz, velocity and acceleration by central differences,
  50 border samples dropped, every regressor column and the force decimated by 10 (Chebyshev I
  anti-alias filter of order 8, zero phase, as MATLAB's decimate).
* ``default`` (nanopos): the same zero-phase Butterworth on position and on the force
  ("parallel filtering": the same filter on both sides of the equation, so the force is not
  decimated with a different filter than the regressors), cut-off 20 Hz, central differences,
  border 200 samples, decimation by 10 without a second filter (the signals are already band
  limited), and samples with |v| below 2 % of max |v| dropped (sign(v) is unreliable there).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from nanopos_cli.errors import DataError


def zero_phase_filter(b, a, x):
    # MATLAB-compatible padding: odd extension of 3 (order) samples
    return signal.filtfilt(b, a, x, padtype="odd", padlen=3 * (max(len(a), len(b)) - 1))


TAIL_DECADES = 200       # a filtered island's response is cut where it has decayed by 1e-200


@functools.lru_cache(maxsize=16)
def _tail_samples(a: tuple) -> int:
    """Samples after which the filter's slowest pole has decayed by 1e-TAIL_DECADES (0: the
    filter is not a stable recursion, filter whole)."""
    r = float(np.max(np.abs(np.roots(a)))) if len(a) > 1 else 0.0
    if not 0.0 < r < 1.0:
        return 0
    return int(math.ceil(TAIL_DECADES * math.log(10) / -math.log(r))) + 3 * len(a)


def tail_samples(a) -> int:
    """``_tail_samples`` of the filter denominator ``a`` (any sequence)."""
    return _tail_samples(tuple(float(v) for v in np.atleast_1d(a)))


def zero_phase_filter_islands(b, a, x):
    """``zero_phase_filter`` of a column that is zero over long stretches (a spline's hat, a
    speed column at rest), the same to the recursion's own rounding (1e-12 of its scale):
    filtfilt is linear, so the column is the sum of its non-zero islands, each filtered over
    itself and the samples its response needs to decay by 1e-200 (padded as the whole record
    is where it touches an end).  Filtered whole, the exponentially decaying response in the
    zero stretches reaches the subnormal floats, which the CPU handles about 20 times slower:
    on a diagnosis, most of its filtering time."""
    x = np.asarray(x, float)
    n = len(x)
    m = tail_samples(a)
    if m == 0:
        return zero_phase_filter(b, a, x)
    nz = np.flatnonzero(x)
    if nz.size == 0:
        return np.zeros(n)
    # islands: non-zero samples closer than 2 m belong together
    cuts = np.flatnonzero(np.diff(nz) > 2 * m)
    starts = np.r_[nz[0], nz[cuts + 1]]
    ends = np.r_[nz[cuts], nz[-1]] + 1
    if np.sum(np.minimum(ends + m, n) - np.maximum(starts - m, 0)) > 0.8 * n:
        return zero_phase_filter(b, a, x)
    y = np.zeros(n)
    for lo, hi in zip(starts, ends):
        wa, wb = max(int(lo) - m, 0), min(int(hi) + m, n)
        y[wa:wb] += zero_phase_filter(b, a, x[wa:wb])
    return y


def decimate_matlab(x: np.ndarray, r: int) -> np.ndarray:
    """MATLAB's decimate(x, r): order-8 Chebyshev I (0.05 dB, 0.8/r), zero phase, then every
    r-th sample aligned to the end of the record."""
    if r == 1:
        return np.asarray(x, float)
    b, a = signal.cheby1(8, 0.05, 0.8 / r)
    y = zero_phase_filter(b, a, np.asarray(x, float))
    nd = len(x)
    nout = int(math.ceil(nd / r))
    nbeg = r - (r * nout - nd)
    return y[nbeg - 1::r]


@dataclass(frozen=True)
class Processing:
    name: str = "default"
    cutoff_Hz: float = 20.0
    order: int = 4
    border: int = 200
    decimate: int = 10
    anti_alias: bool = False          # MATLAB-style decimation filter on every column
    filter_force: bool = True
    min_speed_fraction: float = 0.02
    sample_time_s: float | None = None   # None: the median step of time_s

    @staticmethod
    def published() -> "Processing":
        # the reference script differentiates with its nominal 1 ms step
        return Processing("published", 100.0, 4, 49, 10, True, False, 0.0, 1e-3)


@dataclass
class InverseDynamics:
    """IDIM-LS estimator. ``fit(t, position, force)`` returns self."""
    model: str = "symmetric"                  # symmetric | asymmetric | stribeck
    processing: Processing = field(default_factory=Processing)
    params_: dict = field(init=False, default_factory=dict)
    std_: dict = field(init=False, default_factory=dict)
    intervals_: dict = field(init=False, default_factory=dict)
    rel_error_pct_: float = field(init=False, default=float("nan"))
    residual_std_N_: float = field(init=False, default=float("nan"))
    condition_: float = field(init=False, default=float("nan"))
    samples_used_: int = field(init=False, default=0)
    signals_: dict = field(init=False, default_factory=dict)

    def filter_ba(self, h: float):
        p = self.processing
        return signal.butter(p.order, p.cutoff_Hz / (0.5 / (p.sample_time_s or h)))

    def _signals(self, t, q, f):
        t = np.asarray(t, float)
        q = np.asarray(q, float)
        f = None if f is None else np.asarray(f, float)      # None: positions only
        if len(t) < 500:
            raise DataError(f"too few samples for inverse dynamics ({len(t)}; need >= 500)")
        dt = np.diff(t)
        if np.any(dt <= 0):
            raise DataError("time_s is not strictly increasing")
        h = float(np.median(dt))
        if np.max(np.abs(dt - h)) > 0.1 * h:
            raise DataError("time_s is not evenly sampled (inverse dynamics needs a fixed rate)")
        p = self.processing
        if p.sample_time_s:
            h = p.sample_time_s
        fs = 1.0 / h
        if not 0 < p.cutoff_Hz < fs / 2:
            raise DataError(f"filter cut-off {p.cutoff_Hz} Hz must be below Nyquist {fs / 2:g} Hz")
        b, a = signal.butter(p.order, p.cutoff_Hz / (fs / 2))
        qf = zero_phase_filter(b, a, q)
        v = np.gradient(qf, h)
        acc = np.gradient(v, h)
        ff = zero_phase_filter(b, a, f) if p.filter_force and f is not None else f
        s = slice(p.border, len(q) - (0 if p.name == "published" else p.border))
        return t[s], qf[s], v[s], acc[s], None if ff is None else ff[s], h

    def _regressors(self, v, acc, vs=None):
        sg = np.sign(v)
        if self.model == "symmetric":
            cols = [acc, v, sg, np.ones_like(v)]
            names = ["mass_kg", "viscous_Ns_per_m", "coulomb_friction_N", "offset_N"]
        elif self.model == "asymmetric":
            op, om = (1 + sg) / 2, (1 - sg) / 2
            cols = [acc, v * op, sg * op, v * om, sg * om]
            names = ["mass_kg", "viscous_pos_Ns_per_m", "coulomb_friction_pos_N",
                     "viscous_neg_Ns_per_m", "coulomb_friction_neg_N"]
        elif self.model == "stribeck":
            cols = [acc, v, sg, sg * np.exp(-(np.abs(v) / vs) ** 2), np.ones_like(v)]
            names = ["mass_kg", "viscous_Ns_per_m", "coulomb_friction_N", "stribeck_excess_N",
                     "offset_N"]
        else:
            raise DataError(f"unknown model {self.model!r} (symmetric, asymmetric, stribeck)")
        return np.column_stack(cols), names

    def _solve(self, X, y):
        p = self.processing
        if p.anti_alias:
            Xd = np.column_stack([decimate_matlab(X[:, i], p.decimate) for i in range(X.shape[1])])
            yd = decimate_matlab(y, p.decimate)
        else:
            Xd, yd = X[::p.decimate], y[::p.decimate]
        beta, *_ = np.linalg.lstsq(Xd, yd, rcond=None)
        e = yd - Xd @ beta
        return beta, e, Xd, yd

    def fit(self, t, position_m, force_N):
        t, q, v, acc, f, h = self._signals(t, position_m, force_N)
        keep = np.abs(v) >= self.processing.min_speed_fraction * np.max(np.abs(v))
        if keep.sum() < 100:
            raise DataError("the record hardly moves: too few samples above the speed threshold")
        if self.model == "stribeck":
            vmax = float(np.max(np.abs(v)))
            best = None
            for vs in np.geomspace(vmax * 1e-3, vmax * 0.5, 40):
                X, names = self._regressors(v[keep], acc[keep], vs)
                beta, e, Xd, yd = self._solve(X, f[keep])
                sse = float(e @ e)
                if best is None or sse < best[0]:
                    best = (sse, vs, beta, e, Xd, yd, names)
            _, vs, beta, e, Xd, yd, names = best
            self.params_["stribeck_velocity_m_per_s"] = float(vs)
        else:
            X, names = self._regressors(v[keep], acc[keep])
            beta, e, Xd, yd = self._solve(X, f[keep])
        sd_e = float(np.std(e, ddof=1))
        try:
            cov = sd_e ** 2 * np.linalg.inv(Xd.T @ Xd)
            sd = np.sqrt(np.diag(cov))
        except np.linalg.LinAlgError:
            sd = np.full(len(beta), np.inf)
        for n, bval, s in zip(names, beta, sd):
            self.params_[n] = float(bval)
            self.std_[n] = float(s)
            self.intervals_[n] = [float(bval - 1.96 * s), float(bval + 1.96 * s)]
        self.rel_error_pct_ = float(100 * np.linalg.norm(e) / np.linalg.norm(yd))
        self.residual_std_N_ = sd_e
        self.condition_ = float(np.linalg.cond(Xd))
        self.samples_used_ = int(len(yd))
        self.signals_ = {"time_s": t[keep][::self.processing.decimate][:len(yd)]
                         if not self.processing.anti_alias else None,
                         "velocity_m_per_s": v, "residual_N": e}
        return self

    def summary(self) -> dict:
        return {"method": "inverse-dynamics", "model": self.model,
                "processing": self.processing.__dict__, "params": self.params_,
                "std": self.std_, "intervals": self.intervals_,
                "relative_error_pct": self.rel_error_pct_,
                "residual_std_N": self.residual_std_N_, "condition_number": self.condition_,
                "samples_used": self.samples_used_}
