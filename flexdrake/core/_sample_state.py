"""The repeatable-sample pattern of the fused sensor's in-update readouts (`imu_readout`, `joint_motion`).

A readout's processing state is laid out as [live (n), the last sample's time (1), a copy of live before that
sample (n)]. Drake may run the sensor's update twice at one instant (its initialisation event and the periodic
event at t = 0; the numpy fallback's second call), and the sample must then be processed again from the same start
instead of advancing the filters and the noise twice: `begin_sample` restores or saves the copy.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["begin_sample"]


@numba.njit(cache=True)
def begin_sample(state: np.ndarray, live: int, time: float) -> None:
    """Before processing the sample at `time`: if it repeats the last sample's time, live ← the copy taken before
    that sample; else the copy ← live and the time is recorded. state: [live, time, copy] (2 live + 1,)."""
    if time == state[live]:
        for k in range(live):
            state[k] = state[live + 1 + k]
    else:
        for k in range(live):
            state[live + 1 + k] = state[k]
        state[live] = time
