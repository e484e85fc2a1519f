"""Bring your own controller: the factory protocol the test bench (`flexdrake suite`, the sims) builds controllers by.

A **controller factory** is a callable `factory(setup: ControllerSetup) -> System` (a LeafSystem or a Diagram). The
bench calls it once per run, inside the process that simulates, and wires the returned system **by port name**:

- `arm_state`, from the station's `{arm}.state`: the arm's [q; v] (rad, rad/s);
- `X_WCn`, `F_Cno_W`, `J_WCn`, `valid`, from the sensing (`flexdrake.*`, or `baseline.*` with `--sensing
  baseline`): the endpoint's pose (RigidTransform), the wrench on the link at Cn in world (SpatialForce,
  [torque; force]), the endpoint's 6 × nv Jacobian in world, 1/0;
- `X_WC0`, `X_C0Cn`, `F_Cno_Cn`, `F_Cno_C0`, `F_Cno_C0_std`, `residual_ratio`, from flexdrake's sensing only: the
  same estimate in other frames, its σ, its consistency test;
- `X_WCn_vector`, `F_Cno_W_vector`, `J_WCn_vector`, from flexdrake's (fused, static) sensing only: `X_WCn`,
  `F_Cno_W`, `J_WCn` as vectors served by C++, [p (3); R row-major (9)], [torque; force], the 6 × nv Jacobian
  column-major (reading them costs no Python; the reference controller reads them when offered). They are
  optional (`OPTIONAL_INPUTS`): a controller declaring them must work without them, and the bench leaves them
  unconnected where its sensing does not offer them (the baseline's, the modal estimator's);
- `X_WT_desired`, `V_WT_desired`, `F_desired_T`, `force_selection`, `phase`, from the scenario's schedule
  (`TaskScheduleSource`): the task; `X_WT_desired_vector` the same pose as [p; R row-major] (C++, optional);
  `task_vector`, offered by a schedule that never turns T, the vector ports and `phase` in one vector
  (`flexdrake.control.task_schedule.TASK_VECTOR_LAYOUT`; C++, optional: one read for the four).

Its output port `actuation` (nv joint torques, N·m) drives the arm. The controller may declare any subset of these
inputs and no others (an unknown input name is an error naming it); the simulation's truth (`truth.*`) is never
offered: a controller sees what hardware would. `ControllerSetup` carries what a controller needs to build itself:
the arm-only control plant (kinematics, gravity, effort limits), the flange frame, the link's mounting X_FC0 and
parameters, the task frame X_CnT, the control period, the scenario's gains and, for anything else, the scenario
itself (read it, do not modify it).

`make_reference_controller` is flexdrake's own: `HybridPositionForceController`, behind a `ContourFollower` when
the scenario's `contour.enabled` is set. `load_controller_factory("package.module:function")` imports one by name
(the command line's `--controller MODULE:FACTORY`).
"""

import dataclasses as dc
import importlib
import typing

from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import DiagramBuilder, System

from flexdrake.control.contour_follower import ContourFollower, ContourFollowingConfig
from flexdrake.control.hybrid_controller import HybridControllerGains, HybridPositionForceController
from flexdrake.core.params import FlexibleLinkParams

__all__ = [
    "ARM_INPUTS",
    "FLEXDRAKE_ONLY_INPUTS",
    "OPTIONAL_INPUTS",
    "SCHEDULE_INPUTS",
    "SENSING_INPUTS",
    "ControllerFactory",
    "ControllerSetup",
    "load_controller_factory",
    "make_reference_controller",
]

ARM_INPUTS = ("arm_state",)
SENSING_INPUTS = ("X_WCn", "F_Cno_W", "J_WCn", "valid")
"""The sensing inputs every sensing offers (flexdrake's and the baseline's)."""
FLEXDRAKE_ONLY_INPUTS = (
    "X_WC0",
    "X_C0Cn",
    "F_Cno_Cn",
    "F_Cno_C0",
    "F_Cno_C0_std",
    "residual_ratio",
    "X_WCn_vector",
    "F_Cno_W_vector",
    "J_WCn_vector",
)
"""Sensing inputs only flexdrake's sensing offers (the `*_vector` ones with the fused, static estimator only)."""
OPTIONAL_INPUTS = ("X_WCn_vector", "F_Cno_W_vector", "J_WCn_vector", "X_WT_desired_vector", "task_vector")
"""Inputs left unconnected, not refused, where the sensing does not offer them (their Drake-typed twins are)."""
SCHEDULE_INPUTS = (
    "X_WT_desired",
    "V_WT_desired",
    "F_desired_T",
    "force_selection",
    "phase",
    "X_WT_desired_vector",
    "task_vector",
)
"""The schedule's outputs offered to controllers (`task_vector` only by a schedule that never turns T)."""


@dc.dataclass(frozen=True)
class ControllerSetup:
    """What a controller factory receives (see the module docstring)."""

    control_plant: MultibodyPlant
    """The arm alone, finalised (its own copy: the controller may keep it and its contexts)."""
    flange_frame: Frame
    """The control plant's flange frame, to which the link's base {C0} is fixed."""
    X_FC0: RigidTransform
    """The link's base {C0} in the flange frame."""
    link: FlexibleLinkParams
    """The link's parameters (length, stiffness, mass, ...)."""
    X_CnT: RigidTransform
    """The task frame T in the endpoint frame Cn (T's z the schedule's press axis for the undeformed link)."""
    control_period: float
    """s; the bench samples nothing faster for the controller (its own update period is its choice)."""
    gains: HybridControllerGains
    """The scenario's `controller` section (the reference controller's gains)."""
    contour: ContourFollowingConfig
    """The scenario's `contour` section."""
    scenario: typing.Any
    """The whole scenario (`flexdrake.station.scenario.Scenario`), read-only."""


ControllerFactory = typing.Callable[[ControllerSetup], System]


def make_reference_controller(setup: ControllerSetup) -> System:
    """flexdrake's hybrid position/force controller, behind a `ContourFollower` if `setup.contour.enabled`."""
    controller = HybridPositionForceController(
        setup.control_plant,
        flange_frame=setup.flange_frame,
        X_FC0=setup.X_FC0,
        link=setup.link,
        X_CnT=setup.X_CnT,
        gains=setup.gains,
        control_period=setup.control_period,
    )
    if not setup.contour.enabled:
        return controller
    builder = DiagramBuilder()
    builder.AddNamedSystem("hybrid_controller", controller)
    follower = builder.AddNamedSystem(
        "contour_follower",
        ContourFollower(
            setup.contour, period=setup.control_period, num_velocities=setup.control_plant.num_velocities()
        ),
    )
    for name in ("X_WT_desired", "V_WT_desired", "F_desired_T", "force_selection"):
        builder.ExportInput(follower.GetInputPort(name), name)
        builder.Connect(follower.GetOutputPort(name), controller.GetInputPort(name))
    for name in ("X_WCn", "F_Cno_W", "valid", "arm_state", "J_WCn"):
        builder.ExportInput(controller.GetInputPort(name), name)
        builder.ConnectInput(name, follower.GetInputPort(name))
    for name in ("X_WCn_vector", "F_Cno_W_vector", "J_WCn_vector"):  # the controller's; the follower reads the above
        builder.ExportInput(controller.GetInputPort(name), name)
    builder.ExportOutput(controller.GetOutputPort("actuation"), "actuation")
    builder.ExportOutput(follower.GetOutputPort("n_W"), "n_W")
    diagram = builder.Build()
    diagram.set_name("reference_controller")
    return diagram


def load_controller_factory(spec: str) -> ControllerFactory:
    """The factory named by "package.module:attribute" (e.g. "flexdrake.control.controller_factory:
    make_reference_controller"); raises ValueError naming the spec and what is wrong."""
    module_name, sep, attribute = spec.partition(":")
    if not sep or not module_name or not attribute:
        raise ValueError(f"--controller={spec!r}; expected MODULE:FACTORY, e.g. mypkg.mycontrol:make_controller")
    try:
        module = importlib.import_module(module_name)
    except Exception as e:  # ImportError, or the module's own error (a SyntaxError, ...): one line, not a traceback
        detail = f"{type(e).__name__}: {' '.join(str(e).split())}"
        raise ValueError(f"--controller={spec!r}: cannot import module {module_name!r}: {detail}") from None
    factory = module
    for part in attribute.split("."):
        if not hasattr(factory, part):
            raise ValueError(f"--controller={spec!r}: module {module_name!r} has no attribute {attribute!r}")
        factory = getattr(factory, part)
    if not callable(factory):
        raise ValueError(f"--controller={spec!r}: {attribute!r} is not callable; expected a factory(setup)")
    return factory
