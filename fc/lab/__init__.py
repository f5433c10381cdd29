"""The lab: quadfc's offline experiments, beside the emulator (docs/CONTROL.md).

What the emulator runs is in fc/ (the :class:`fc.runner.Simulation`, the flight
controller, :class:`fc.waypoints.WaypointPath` for missions); this package flies that same
Simulation headless and studies the flights: the headless flight and its recorder
(fc/lab/flight.py), the flight log's columns (fc/lab/log.py), the analytic reference
trajectories (fc/lab/trajectories.py), metrics and reports (fc/lab/analysis.py) and the
``python -m fc run`` / ``compare`` commands (fc/lab/cli.py). Nothing in fc/ outside this
package imports it (tests/lab/test_layering.py checks that); only ``python -m fc``'s
command line dispatches to it.
"""
