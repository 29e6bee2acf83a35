"""The rate PID's D term in hover: its noise and the trade of it against margin and rise.

* :mod:`hexagcs.filters.dterm.noise`: the D term's RMS in hover from the filtered gyro,
  read at the loop's ticks.
* :mod:`hexagcs.filters.dterm.sensitivity`: the hover gyro as other gains would fly it
  (the loop's change of sensitivity).
* :mod:`hexagcs.filters.dterm.trade`: the designs traded per axis and the one chosen.

See docs/filters.md.
"""
