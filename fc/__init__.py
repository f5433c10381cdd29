"""quadfc's flight controller: scheduler, controllers, mixer, modes, MAVLink (see
docs/ARCHITECTURE.md)."""

import os

#: the airframe ``python -m fc`` (the emulator and the offline runs) flies unless told
DEFAULT_AIRFRAME = "x500"

#: the environment variables that size the BLAS thread pools numpy and scipy load
#: (OpenBLAS reads the first three, MKL the last two)
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS",
                    "MKL_NUM_THREADS")


def single_threaded_blas() -> None:
    """Ask for one BLAS thread, unless the user sized the pool: call before numpy loads.

    The vehicle's linear algebra is on 12x12 matrices at most (the LQR gain, the mixer's
    inverse), where BLAS worker threads never help; after each call they spin for ~0.1 s
    on another core, on a small machine the ground station's. ``python -m fc`` calls this
    first thing; a program that embeds the emulator decides for itself.
    """
    if any(name in os.environ for name in BLAS_THREAD_VARS):
        return  # the user's choice (OpenBLAS would read OPENBLAS_NUM_THREADS first)
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    os.environ["MKL_NUM_THREADS"] = "1"
