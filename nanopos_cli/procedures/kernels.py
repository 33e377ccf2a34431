"""Every compiled kernel of the package put into the kernel cache (physics/kernel_cache.py): the
simulator's (backends/sim_compile.py), the rest watch's fit and the analyses' (the zero-phase
filter of a diagnosis, the periodogram).  The package's build runs this module (setup.py), so that no command of an
installed nanopos stops to compile."""

from __future__ import annotations

import time


def compile_analyses() -> float:
    """The rest fit's and the diagnosis' kernels compiled (or loaded) on small data; the seconds it took."""
    import numpy as np

    from nanopos_cli.control.rest_fit import fit
    from nanopos_cli.diagnose.periodogram import lombscargle_grid
    from nanopos_cli.estimators import zero_phase
    t0 = time.perf_counter()
    x = np.linspace(0.0, 1.0, 64)
    lombscargle_grid(x, np.sin(7 * x), 1.0, 2.0, 4)
    zero_phase.compile_kernels()
    fit(x, np.exp(-x), x[:32], np.sin(x[:32]), 3e-9, 3.0)          # the rest watch's fit
    fit(x, x[:0], x[:32], np.sin(x[:32]), 3e-9, 3.0)
    return time.perf_counter() - t0


def compile_everything() -> float:
    from nanopos_cli.backends.sim_compile import compile_all
    return compile_all() + compile_analyses()


if __name__ == "__main__":
    print(f"nanopos: compiled kernels in {compile_everything():.1f} s")
