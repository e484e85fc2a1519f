"""A zero-order hold that also samples at initialisation (Drake's holds start at zero until their first sample)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

__all__ = ["InitializedZeroOrderHold"]


class InitializedZeroOrderHold(LeafSystem):
    """Holds its input, sampled every `period` s from t = 0 and once at initialisation.

    .. pydrake_system::

        name: InitializedZeroOrderHold
        input_ports:
        - u
        output_ports:
        - y

    `systems.primitives.ZeroOrderHold` outputs zeros until its first periodic sample, which lands inside the first
    step, after anything evaluated at initialisation (publishers, loggers, other systems' initialisation events)
    has already read it. Gravity in {C0} that reads zero would silently turn the self-weight model off for that
    sample; this hold has the right value from the start.
    """

    def __init__(self, period: float, size: int) -> None:
        super().__init__()
        if not period > 0:
            raise ValueError(f"InitializedZeroOrderHold: period={period!r}; expected > 0 (s)")
        self._u = self.DeclareVectorInputPort("u", size)
        state = self.DeclareDiscreteState(size)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclareStateOutputPort("y", state)

    def _sample(self, context: Context, discrete_state: DiscreteValues) -> None:
        discrete_state.set_value(np.asarray(self._u.Eval(context)))
