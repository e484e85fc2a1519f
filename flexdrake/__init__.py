"""flexdrake: a strain-gauged flexible robot link as an endpoint pose and force sensor, as Drake systems.

The numerical core (no Drake types) is imported eagerly; the Drake systems are imported on first use so that
`import flexdrake` stays light for command-line use.
"""

from __future__ import annotations

import importlib
import typing

from flexdrake.params import FlexibleLinkParams

__version__ = "0.1.0"

# Public name -> module that defines it (imported lazily on first attribute access).
_LAZY: dict[str, str] = {
    # numerical core
    "LinkEstimator": "flexdrake.estimator",
    "LinkEstimate": "flexdrake.estimator",
    "RodLoad": "flexdrake.rod",
    "RodSolution": "flexdrake.rod",
    "solve_rod": "flexdrake.rod",
    # simulated link and arm
    "AddFlexibleLink": "flexdrake.simulated_link",
    "FlexibleLinkModel": "flexdrake.simulated_link",
    "AddPaperLoadFixture": "flexdrake.simulated_link",
    "SolveLinkStaticEquilibrium": "flexdrake.simulated_link",
    "StrainGaugeArray": "flexdrake.strain_gauges",
    "GaugeNoiseConfig": "flexdrake.strain_gauges",
    "ChannelFault": "flexdrake.strain_gauges",
    "HangingWeights": "flexdrake.loads",
    "LoadStep": "flexdrake.loads",
    "AddUr5e": "flexdrake.models",
    "AddTable": "flexdrake.models",
    # Drake systems
    "FlexibleLinkEstimator": "flexdrake.estimator_system",
    "FlexibleEndpoint": "flexdrake.endpoint_system",
    "AddFlexibleLinkSensing": "flexdrake.sensing",
    "FlexibleLinkSensing": "flexdrake.sensing",
    "RigidLinkBaseline": "flexdrake.baselines",
    "WristForceTorqueBaseline": "flexdrake.baselines",
    "EstimateVisualizer": "flexdrake.visualizer",
    # control and scenarios
    "HybridPositionForceController": "flexdrake.hybrid_controller",
    "HybridControllerGains": "flexdrake.hybrid_controller",
    "TaskPhase": "flexdrake.task_schedule",
    "TaskSchedule": "flexdrake.task_schedule",
    "TaskScheduleSource": "flexdrake.task_schedule",
    "Scenario": "flexdrake.scenario",
    "load_scenario": "flexdrake.scenario",
    "MakeFlexibleArmStation": "flexdrake.station",
    "MakeControlPlant": "flexdrake.station",
}

__all__ = ["FlexibleLinkParams", *_LAZY]


def __getattr__(name: str) -> typing.Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'flexdrake' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
