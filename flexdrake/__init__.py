"""flexdrake: a strain-gauged flexible robot link as an endpoint pose and force sensor, as Drake systems.

The subpackages are the layers (docs/architecture.md): `flexdrake.core` (numpy/scipy, no Drake), `flexdrake.sim`
(the simulated world), `flexdrake.systems` (Drake systems over the core), `flexdrake.control` and
`flexdrake.station`. Every public name is importable from here too; only the link parameters are imported eagerly,
the rest on first use, so that `import flexdrake` stays light (and Drake-free) for command-line use.
"""

from __future__ import annotations

import importlib
import typing

from flexdrake.core.params import FlexibleLinkParams

__version__ = "0.1.0"

# Public name -> module that defines it (imported lazily on first attribute access).
_LAZY: dict[str, str] = {
    # numerical core
    "EstimatorConfig": "flexdrake.core.estimator_config",
    "LinkEstimator": "flexdrake.core.estimator",
    "LinkEstimate": "flexdrake.core.estimator",
    "RodLoad": "flexdrake.core.rod",
    "RodSolution": "flexdrake.core.rod",
    "solve_rod": "flexdrake.core.rod",
    "ImuReadout": "flexdrake.core.imu_readout",
    "JointMotionReadout": "flexdrake.core.joint_motion",
    "GaugeBridges": "flexdrake.core.gauge_bridges",
    "models_dir": "flexdrake.core.resources",
    "shipped_file": "flexdrake.core.resources",
    # simulated link and arm
    "AddFlexibleLink": "flexdrake.sim.simulated_link",
    "FlexibleLinkModel": "flexdrake.sim.simulated_link",
    "AddPaperLoadFixture": "flexdrake.sim.simulated_link",
    "SolveLinkStaticEquilibrium": "flexdrake.sim.simulated_link",
    "StrainGaugeArray": "flexdrake.sim.strain_gauges",
    "GaugeNoiseConfig": "flexdrake.sim.strain_gauges",
    "ChannelFault": "flexdrake.sim.strain_gauges",
    "HangingWeights": "flexdrake.sim.loads",
    "LoadStep": "flexdrake.sim.loads",
    "AddUr5e": "flexdrake.sim.models",
    "AddTable": "flexdrake.sim.models",
    # Drake systems
    "FlexibleLinkEstimator": "flexdrake.systems.link_estimator",
    "FlexibleEndpoint": "flexdrake.systems.endpoint",
    "FlexibleLinkSensor": "flexdrake.systems.link_sensor",
    "PlantStateReadout": "flexdrake.systems.link_sensor",
    "ClampMotionFromJoints": "flexdrake.systems.clamp_motion",
    "ClampMotionFromImu": "flexdrake.systems.clamp_motion",
    "AddFlexibleLinkSensing": "flexdrake.systems.sensing",
    "FlexibleLinkSensing": "flexdrake.systems.sensing",
    "RigidLinkBaseline": "flexdrake.systems.baselines",
    "WristForceTorqueBaseline": "flexdrake.systems.baselines",
    "EstimateVisualizer": "flexdrake.systems.visualizer",
    # control and scenarios
    "HybridPositionForceController": "flexdrake.control.hybrid_controller",
    "HybridControllerGains": "flexdrake.control.hybrid_controller",
    "TaskPhase": "flexdrake.control.task_schedule",
    "TaskSchedule": "flexdrake.control.task_schedule",
    "TaskScheduleSource": "flexdrake.control.task_schedule",
    "Scenario": "flexdrake.station.scenario",
    "load_scenario": "flexdrake.station.scenario",
    "MakeFlexibleArmStation": "flexdrake.station.flexible_arm_station",
    "MakeControlPlant": "flexdrake.station.flexible_arm_station",
    "AddSimulatedFlexibleLinkSensing": "flexdrake.station.simulated_sensing",
    "SimulatedFlexibleLinkSensing": "flexdrake.station.simulated_sensing",
}

__all__ = ["FlexibleLinkParams", *_LAZY]


def __getattr__(name: str) -> typing.Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'flexdrake' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
