"""A test helper: a system that records vector inputs once per sample period, in the middle of it."""

import numpy as np
from pydrake.systems.framework import LeafSystem


class MidPeriodSampler(LeafSystem):
    """Records its inputs at offset period/2 of every period (the values a sampled system holds since its last
    sample instant), into `samples[name]` (a list of copies)."""

    def __init__(self, sizes: dict[str, int], period: float) -> None:
        super().__init__()
        self.inputs = {name: self.DeclareVectorInputPort(name, size) for name, size in sizes.items()}
        self.samples: dict[str, list[np.ndarray]] = {name: [] for name in sizes}

        def record(context) -> None:
            for name, port in self.inputs.items():
                self.samples[name].append(port.Eval(context).copy())

        self.DeclarePeriodicPublishEvent(period, period / 2, record)


def sample_outputs(builder, systems: dict, ports: dict[str, int], period: float) -> dict[str, MidPeriodSampler]:
    """One `MidPeriodSampler` per system of `systems` ({name: system}), its inputs wired to the system's output
    ports named in `ports` ({port name: size}); returns {name: sampler}."""
    samplers = {}
    for name, system in systems.items():
        samplers[name] = builder.AddSystem(MidPeriodSampler(ports, period))
        for port in ports:
            builder.Connect(system.GetOutputPort(port), samplers[name].inputs[port])
    return samplers
