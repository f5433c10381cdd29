"""The lab: quadfc's offline experiments, beside the emulator (docs/LAB.md).

What the emulator runs is in fc/ (the :class:`fc.runner.Simulation`, the flight
controller, :class:`fc.waypoints.WaypointPath` for missions); this package flies that same
Simulation headless and studies the flights: the headless flight and its recorder
(fc/lab/flight.py), the flight log's columns (fc/lab/log.py), the analytic reference
trajectories (fc/lab/trajectories.py), metrics and reports (fc/lab/analysis.py), the
notebook API (fc/lab/experiment.py ``Flight``), sweeps on Ray (fc/lab/sweep.py), the
Gymnasium environments (fc/lab/gym_env.py) and the ``python -m fc run`` / ``compare`` /
``sweep`` commands (fc/lab/cli.py). Nothing in fc/ outside this
package imports it (tests/lab/test_layering.py checks that); only ``python -m fc``'s
command line dispatches to it.
"""

__all__ = ["Flight", "FlightResult", "fly_trajectory"]


def __getattr__(name: str):
    # lazy, so ``python -m fc --help`` (which imports fc.lab.cli) loads no numpy
    if name in ("Flight", "FlightResult"):
        from fc.lab import experiment  # noqa: PLC0415

        return getattr(experiment, name)
    if name == "fly_trajectory":
        from fc.lab.flight import fly_trajectory  # noqa: PLC0415

        return fly_trajectory
    raise AttributeError(f"module 'fc.lab' has no attribute {name!r}")
