"""Gyro noise and the filters against it: the autopilots' digital filters, spectra of the
gyro from flight logs, the post-filter spectrum a filter set would give, and a recommended
notch and low-passes with what each costs in phase at the crossover.

* :mod:`hexagcs.filters.digital`: ArduPilot's and PX4's filters as second-order sections.
* :mod:`hexagcs.filters.filterset`: a vehicle's filters; their response and phase lag at a
  crossover (:func:`~hexagcs.filters.filterset.phase_lag_deg`).
* :mod:`hexagcs.filters.logdata`: fast gyro samples of a log, in batches.

What differs per autopilot (where its log keeps the gyro, which filters its parameters set
up and at which rate each runs) is its profile's
:class:`~hexagcs.autopilots.base.FilterModel`, found from the log's kind.
* :mod:`hexagcs.filters.spectra`: Welch spectra, peaks, motor harmonics against throttle.
* :mod:`hexagcs.filters.analysis`: re-filtering a log, the recommendation, the report.
* :mod:`hexagcs.filters.joint`: the filters and the rate gains designed together.
* :mod:`hexagcs.filters.dterm`: the rate PID's D term in hover, its noise and its trade.

See docs/filters.md.
"""
