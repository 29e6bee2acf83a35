"""Many vehicles per kernel call: Monte Carlo flights of one flight plan.

Each vehicle keeps its own plant, controller, geometry and noise; they share the inputs
(the flight plan). One compiled call flies a whole batch, so the per-call cost of leaving
Python (argument checks, array unpacking, the return) is paid once per batch instead of
once per vehicle, and the records come back as one array. :func:`fly_cores` is the
readable way in: it gathers the state of :class:`sitl.core.SimCore` objects, flies them
and writes their state back, so a batched flight and one vehicle flown alone through
:meth:`SimCore.run` give identical records (a test holds them together).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from sitl.fast import layout as L
from sitl.fast.kernel import run


@njit(cache=True)
def run_batch(
    xs, auxs, rings, cms, pps, cps, geoms, mixers, inputs, fast_noise, tick_noise, recs, imus
):
    """Fly ``xs.shape[0]`` vehicles through the same ``inputs``.

    Every argument but ``inputs`` has one leading row per vehicle and the shape that
    :func:`sitl.fast.kernel.run` takes for one; ``fast_noise`` and ``tick_noise`` may have
    zero rows per vehicle (noise off for the whole batch); ``imus`` has none (a batch does
    not record the IMU sample by sample).
    """
    for b in range(xs.shape[0]):
        run(
            xs[b],
            auxs[b],
            rings[b],
            cms[b],
            pps[b],
            cps[b],
            geoms[b],
            mixers[b],
            inputs,
            fast_noise[b],
            tick_noise[b],
            recs[b],
            imus[b],
        )


def fly_cores(cores: Sequence, inputs: np.ndarray) -> np.ndarray:
    """Advance every core by ``len(inputs)`` control periods in one kernel call.

    Parameters
    ----------
    cores : sequence of sitl.core.SimCore
        Vehicles with the same rotor count and loop rates.
    inputs : (n, IN_SIZE) array
        The per-period inputs all of them fly.

    Returns
    -------
    (len(cores), n, R_SIZE) array
        The records of each vehicle, as :meth:`SimCore.run` returns them.
    """
    inputs = np.ascontiguousarray(inputs, dtype=np.float64)
    n = inputs.shape[0]
    if not cores:
        return np.zeros((0, n, L.R_SIZE))
    first = cores[0]
    for c in cores:
        if c.n_rotors != first.n_rotors or c.nsub != first.nsub:
            raise ValueError("a batch flies vehicles of one rotor count and loop rate")
    has = {c.has_noise for c in cores}
    if len(has) > 1:
        raise ValueError("a batch flies vehicles all with noise or all without")
    rows = n if has.pop() else 0
    fast = np.empty((len(cores), rows * first.nsub, L.N_FAST))
    tick = np.empty((len(cores), rows, L.N_TICK))
    if rows:
        for b, c in enumerate(cores):
            c.noise_into(fast[b], tick[b])
    xs = np.stack([c.x for c in cores])
    auxs = np.stack([c.aux for c in cores])
    rings = np.stack([c.ring for c in cores])
    cms = np.stack([c.cm for c in cores])
    pps = np.stack([c.pp for c in cores])
    cps = np.stack([c.cp for c in cores])
    geoms = np.stack([c.geom for c in cores])
    mixers = np.stack([c.mixer for c in cores])
    recs = np.zeros((len(cores), n, L.R_SIZE))
    imus = np.zeros((len(cores), 0, L.N_IMU))
    run_batch(xs, auxs, rings, cms, pps, cps, geoms, mixers, inputs, fast, tick, recs, imus)
    for b, c in enumerate(cores):
        c.x[:] = xs[b]
        c.aux[:] = auxs[b]
        c.ring[:] = rings[b]
        c.cm[:] = cms[b]
        c.tick += n
    return recs
