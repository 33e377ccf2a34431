"""Laser interferometer: resolution (quantisation step), white noise, optional drift."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

try:                                    # compiled where numba is installed (the same numbers)
    from nanopos_cli.physics import normal_draws
    from nanopos_cli.physics.kernel import quantised_stats
except ImportError:                     # pragma: no cover - numba is a dependency
    normal_draws = quantised_stats = None


@dataclass(frozen=True)
class SensorParams:
    resolution_m: float = 10e-9
    noise_rms_m: float = 3e-9
    sample_rate_Hz: float = 1000.0


BUFFER = 4096          # noise values drawn at a time (more where one read needs more)


class Interferometer:
    """Readings of a true position: its noise drawn by ``rng`` a buffer at a time.  The
    buffers are views of one stream; a compiled loop may draw some ahead (``ahead``), which
    the next refills then take: numpy's normal draws are the same values whether drawn at
    once or in pieces, so the readings do not change."""

    def __init__(self, params: SensorParams, rng: np.random.Generator, drift_fn=None):
        self.p = params
        self.rng = rng
        self.drift_fn = drift_fn
        self._store = np.empty(0)       # the noise drawn: the current buffer, then ahead
        self._end = 0                   # drawn up to here
        self._pos = self._size = 0      # the current buffer: store[pos:pos + size]
        self._buf = self._store
        self._i = 0
        self._normals = None            # the compiled draws (physics/normal_draws.py)

    def _noise(self, n: int) -> np.ndarray:
        out = self._take(n)
        return np.zeros(n) if out is None else out

    def _take(self, n: int) -> np.ndarray | None:
        if self.p.noise_rms_m <= 0:
            return None
        if self._i + n > self._buf.size:
            self.refill(n)
        out = self._buf[self._i:self._i + n]
        self._i += n
        return out

    def noise_buffer(self) -> tuple[np.ndarray, int]:
        """The drawn noise and the index of the next unused value (for a compiled loop that
        reads as ``scalar`` does; ``refill`` and ``used`` keep the stream the same)."""
        return self._buf, self._i

    def refill(self, n: int = 1) -> np.ndarray:
        """The next noise buffer (at least BUFFER values), drawn whenever the present one
        cannot hold the n readings asked for; what it had left is not used."""
        size = max(BUFFER, n)
        self._ensure(self._pos + self._size + size)
        self._pos += self._size
        self._size, self._i = size, 0
        self._buf = self._store[self._pos:self._pos + size]
        return self._buf

    def _ensure(self, end: int) -> None:
        """The stream drawn up to ``end`` (a position in the store), into the store's room
        after what is drawn; where the room runs out, the values from the current buffer on
        move to the store's start (the store grows where they need more).  Drawn as numpy's
        ``normal`` draws them: the scale times a standard normal, value by value (compiled:
        physics/normal_draws.py)."""
        if end <= self._end:
            return
        if end > self._store.size:
            need = end - self._pos
            store = self._store if 2 * need <= self._store.size else \
                np.empty(max(4 * need, 8 * BUFFER))
            store[:self._end - self._pos] = self._store[self._pos:self._end].copy()
            self._end, end, self._pos, self._store = self._end - self._pos, need, 0, store
        room = self._store[self._end:end]
        if normal_draws is not None:
            if self._normals is None:
                self._normals = normal_draws.Stream(self.rng)
            self._normals.draw(room, self.p.noise_rms_m)
        else:                           # pragma: no cover - numba is a dependency
            self.rng.standard_normal(out=room)
            room *= self.p.noise_rms_m
        self._end = end
        self._buf = self._store[self._pos:self._pos + self._size]

    def ahead(self, buffers: int) -> tuple[np.ndarray, np.ndarray]:
        """For a compiled loop: the stream with ``buffers`` more BUFFER-sized buffers drawn
        after the current one, and its state [start of the current buffer, its size, the
        next index in it, the buffers drawn after it] (positions in the stream)."""
        if self.p.noise_rms_m > 0:
            self._ensure(self._pos + self._size + buffers * BUFFER)
        after = (self._end - self._pos - self._size) // BUFFER
        return self._store, np.array([self._pos, self._size, self._i, after], dtype=np.int64)

    def used_ahead(self, state: np.ndarray) -> None:
        """A compiled loop's stream state handed back (``ahead``'s): the buffer it reads now
        and the index in it."""
        self._pos, self._size, self._i = int(state[0]), int(state[1]), int(state[2])
        self._buf = self._store[self._pos:self._pos + self._size]

    def used(self, i: int) -> None:
        self._i = i

    def scalar(self, true_m: float, t_s: float) -> float:
        """One reading of a true position at time t."""
        x = true_m
        if self.p.noise_rms_m > 0:
            if self._i >= self._buf.size:
                self.refill()
            x += float(self._buf[self._i])
            self._i += 1
        if self.drift_fn is not None:
            x += float(self.drift_fn(t_s))
        q = self.p.resolution_m
        return round(x / q) * q if q > 0 else x

    def block(self, true_m: float, t_s: float, n: int) -> tuple[float, float]:
        """(mean, last) of n consecutive readings of a position that is still over the block."""
        noise = self._take(n)
        off = true_m + (float(self.drift_fn(t_s)) if self.drift_fn is not None else 0.0)
        q = self.p.resolution_m
        if noise is None:
            v = round(off / q) * q if q > 0 else off
            return v, v
        if q > 0:
            if quantised_stats is not None:
                return quantised_stats(noise, off, q)
            r = np.rint((noise + off) * (1.0 / q))
            return float(r.mean()) * q, float(r[-1]) * q
        x = noise + off
        return float(x.mean()), float(x[-1])

    def measure(self, true_m: np.ndarray, t_s: np.ndarray) -> np.ndarray:
        """Measured positions for true positions at times t (arrays of equal length)."""
        x = np.asarray(true_m, dtype=float) + self._noise(np.size(true_m))
        if self.drift_fn is not None:
            x = x + self.drift_fn(np.asarray(t_s, dtype=float))
        q = self.p.resolution_m
        if q > 0:
            x = np.round(x / q) * q
        return x
