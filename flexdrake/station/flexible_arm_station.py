"""The flexible-arm station: arm + simulated flexible link + gauges + estimators (+ table, loads, Meshcat).

`MakeFlexibleArmStation(scenario, meshcat=None)` returns a Diagram whose exported ports are the whole interface to a
controller, named `{instance}.{port}`:

| port | direction | what |
|---|---|---|
| `{arm}.actuation` | in | arm joint torques (N·m) |
| `{arm}.state` | out | arm [q; v] |
| `flexdrake.X_WCn`, `.F_Cno_W`, `.J_WCn`, `.valid` | out | flexdrake's estimates (gauges + joint kinematics) |
| `flexdrake.X_WC0`, `.X_C0Cn`, `.F_Cno_Cn`, `.F_Cno_C0`, `.shape_C0` | out | the same estimate, other frames |
| `flexdrake.F_Cno_C0_std` | out | σ of each F_Cno_C0 component for the gauges' noise (F_x: poorly observed) |
| `flexdrake.residual_ratio` | out | the readings' consistency test (> 1: re-fitted without a station, or `valid` 0) |
| `flexdrake.gravity_C0` | out | gravity in {C0} as the estimator uses it (held at the gauge instants for "model") |
| `flexdrake.X_WCn_vector`, `.F_Cno_W_vector`, `.J_WCn_vector` | out | the same as vectors, served by C++ (below) |
| `flexdrake.X_WC0_vector`, `.X_C0Cn_vector`, `.F_Cno_Cn_vector`, `.F_Cno_C0_vector` | out | likewise, other frames |
| `flexdrake.clamp_motion_used`, `.held_by_contact` | out | the [a_C0, ω, α] used; 1 if the contact gate held it |
| `baseline.X_WCn`, `.F_Cno_W`, `.J_WCn`, `.valid` | out | rigid-link kinematics + wrist force/torque sensor |
| `gauges.strains`, `gauges.strains_true` | out | gauge readings, with and without non-idealities |
| `truth.X_WCn`, `truth.contact_force_W`, `truth.in_contact` | out | simulation truth, for evaluation only (note 1) |
| `truth.X_WCn_vector` | out | the true X_WCn as [p; R row-major] (no RigidTransform made; note 1) |
| `truth.X_WCn_at_gauges_vector` | out | the same sampled at flexdrake's gauge instants (its sensing; note 1) |
| `truth.plant_state_at_gauges` | out | `truth="ports"`, flexdrake's sensing: the plant's [q; v] held there (note 1) |
| `plant.state`, `plant.contact_results`, `plant.body_poses`, `plant.reaction_forces` | out | the plant's own |
| `plant.link_generalized_contact_forces` | out | with a probe: the link's generalized contact forces |
| `loads.mass` | out | the weight hanging on the extension bar now (kg), with `scenario.loads` |

The `*_vector` ports are the fused sensor's state, sliced in C++ (present when `estimator.dynamics` is "static"):
poses as [p (3, m); R row-major (9)], wrenches as [torque; force], J_WCn as the 6 × nv matrix column-major.
`truth.contact_force_W` is the force the table applies on the probe (world, N). (1) A station built with
`truth="ports"` (the runs') leaves out the truth systems whose values a caller recovers after a run from logged C++
ports: `truth.contact_force_W` and `truth.in_contact` where `probe_contact_truth` can recover them (from `plant.state`
and `plant.link_generalized_contact_forces`); `truth.X_WCn` and `truth.X_WCn_vector` (the pose of a logged
`plant.state` by `endpoint_truth(station).pose_vectors`), unless a recording draws hanging weights at that pose; and
`truth.X_WCn_at_gauges_vector`, replaced by `truth.plant_state_at_gauges` (a C++ `ZeroOrderHold` of `plant.state` at
the gauge instants, its pose likewise). That hold is zero until its first update, which runs at the initial
instant after the loggers' publish of initialisation: a log's row of the initial instant holds zeros there, where the
sampled pose is that of the initial state (the logged `plant.state` of that row). `baseline.valid` is constant 1.
`estimates` ("both", the default; "flexdrake"; "baseline") chooses which sensing is built: a run that reads one
does not pay for the other (the `flexdrake.*` and `gauges.*` ports, or the `baseline.*` ports, are then absent).
flexdrake's sensing is the fused `FlexibleLinkSensor` (one Python update per gauge sample; the estimate of the
gauge instant, docs/simulation.md section 3).
The arm-only control plant that the estimators use is built by `MakeControlPlant(scenario)`; build another one with
the same function for a controller.
"""

from __future__ import annotations

import dataclasses as dc
import functools
import warnings

import numpy as np
from pydrake.geometry import Meshcat, ProximityProperties
from pydrake.lcm import DrakeLcm
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
)
from pydrake.multibody.tree import JacobianWrtVariable, ModelInstanceIndex
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold
from pydrake.visualization import ApplyVisualizationConfig

from flexdrake.core import paper
from flexdrake.sim.loads import HangingWeights
from flexdrake.sim.models import AddContactSurface, AddTable, make_parser
from flexdrake.sim.simulated_link import (
    DEFAULT_DAMPING_RATIO,
    AddFlexibleLink,
    FlexibleLinkModel,
    default_damping_ratio,
    minimum_stable_damping_ratio,
)
from flexdrake.sim.truth import ContactForceSensor, FramePoseTruth, ProbeContactTruth
from flexdrake.station.scenario import Scenario
from flexdrake.station.simulated_sensing import AddSimulatedFlexibleLinkSensing, SimulatedFlexibleLinkSensing
from flexdrake.systems.serial_chain import pose_chain_from_plant
from flexdrake.systems.visualizer import (
    ContactPointVisualizer,
    EstimateVisualizer,
    HangingWeightVisualizer,
    WellObservedForce,
)

__all__ = [
    "MakeControlPlant",
    "MakeFlexibleArmStation",
    "StationParts",
    "endpoint_truth",
    "initial_arm_positions",
    "probe_contact_truth",
    "solve_flange_ik",
]

_TABLE_HALF_THICKNESS = 0.025  # m, table.sdf: the surface frame is this far above the table body
_LINK_INSTANCE = "flexible_link"  # the link's model instance (`AddFlexibleLink`'s name)
_ENDPOINT_FRAME = "Cn"  # the link's endpoint frame in that instance (`FlexibleLinkModel.endpoint_frame`)
_TRUTHS = ("systems", "ports")


@functools.cache
def _in_process_lcm() -> DrakeLcm:
    """ApplyVisualizationConfig also publishes the scene over LCM; this in-process bus (memq, no subscribers) keeps
    that off the network. One per process, alive for the process (the diagrams keep only a pointer to it)."""
    return DrakeLcm("memq://")


@dc.dataclass(eq=False)
class StationParts:
    """What `BuildFlexibleArmStation` added (for scripts that need the pieces, e.g. to set initial conditions)."""

    plant: MultibodyPlant
    arm: ModelInstanceIndex
    link_model: FlexibleLinkModel
    control_plant: MultibodyPlant
    sensing: SimulatedFlexibleLinkSensing
    q0: np.ndarray
    X_FC0: RigidTransform


def _add_arm(plant: MultibodyPlant, scenario: Scenario) -> ModelInstanceIndex:
    parser = make_parser(plant)
    parser.SetAutoRenaming(True)
    cfg = scenario.arm
    url = cfg.model
    models = parser.AddModels(url=url) if "://" in url else parser.AddModels(file_name=url)
    if len(models) != 1:
        raise ValueError(f"Scenario.arm.model={url!r} holds {len(models)} model instances; expected one arm")
    arm = models[0]
    if plant.GetModelInstanceName(arm) != cfg.name:
        plant.RenameModelInstance(arm, cfg.name)
    if not plant.HasFrameNamed(cfg.base_frame, arm):
        raise ValueError(f"Scenario.arm.base_frame={cfg.base_frame!r} is not a frame of {url!r}")
    if not plant.HasFrameNamed(cfg.flange_frame, arm):
        raise ValueError(f"Scenario.arm.flange_frame={cfg.flange_frame!r} is not a frame of {url!r}")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(cfg.base_frame, arm), cfg.X_WB.GetDeterministicValue())
    return arm


def MakeControlPlant(scenario: Scenario) -> MultibodyPlant:
    """The arm alone, finalised (continuous: it is a model for kinematics and gravity, not for simulation)."""
    plant = MultibodyPlant(0.0)
    _add_arm(plant, scenario)
    plant.Finalize()
    return plant


def initial_arm_positions(scenario: Scenario, control_plant: MultibodyPlant) -> np.ndarray:
    """The arm's q at the start (rad): `arm.q0`, or the IK of `arm.initial_flange_pose` seeded by it.

    Raises:
        ValueError: naming `arm.q0` if it does not have one value per joint position of the arm.
    """
    q0 = np.asarray(scenario.arm.q0, dtype=float)
    if q0.size != control_plant.num_positions():
        raise ValueError(
            f"Scenario: arm.q0={q0.tolist()!r} has {q0.size} values; the arm {scenario.arm.name!r} has "
            f"{control_plant.num_positions()} joint positions"
        )
    if scenario.arm.initial_flange_pose is not None:
        q0 = solve_flange_ik(
            control_plant, scenario.arm.flange_frame, scenario.arm.initial_flange_pose.GetDeterministicValue(), q0
        )
    return q0


def solve_flange_ik(
    control_plant: MultibodyPlant, flange_frame: str, X_WF_desired: RigidTransform, q_seed: np.ndarray
) -> np.ndarray:
    """Joint positions putting the flange at X_WF_desired, by damped Newton from q_seed (raises if unreachable)."""
    context = control_plant.CreateDefaultContext()
    frame = control_plant.GetFrameByName(flange_frame)
    world = control_plant.world_frame()
    q = np.array(q_seed, dtype=float)
    for _ in range(200):
        control_plant.SetPositions(context, q)
        X = control_plant.CalcRelativeTransform(context, world, frame)
        R_err = X_WF_desired.rotation().multiply(X.rotation().inverse())
        err = np.concatenate(
            [R_err.ToAngleAxis().angle() * R_err.ToAngleAxis().axis(), X_WF_desired.translation() - X.translation()]
        )
        if np.linalg.norm(err) < 1e-10:
            return (q + np.pi) % (2 * np.pi) - np.pi
        J = control_plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kQDot, frame, np.zeros(3), world, world
        )
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), err)
        # Small steps stay on the seed's branch (elbow, wrist), so the seed chooses the configuration.
        q = q + dq * min(1.0, 0.2 / max(np.linalg.norm(dq), 1e-300))
    raise ValueError(f"solve_flange_ik: no joint positions reach the flange pose {X_WF_desired} (residual {err})")


_ESTIMATES = ("both", "flexdrake", "baseline")


def BuildFlexibleArmStation(
    builder: DiagramBuilder,
    scenario: Scenario,
    meshcat: Meshcat | None = None,
    *,
    estimates: str = "both",
    truth: str = "systems",
) -> StationParts:
    """Adds the station's systems to `builder` (see `MakeFlexibleArmStation`), without exporting ports."""
    if estimates not in _ESTIMATES:
        raise ValueError(f"BuildFlexibleArmStation: estimates={estimates!r}; expected one of {_ESTIMATES}")
    if truth not in _TRUTHS:
        raise ValueError(f"BuildFlexibleArmStation: truth={truth!r}; expected one of {_TRUTHS}")
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    plant.set_name("plant")
    arm = _add_arm(plant, scenario)
    link = scenario.link.load_params()
    X_FC0 = scenario.link.X_FC0.GetDeterministicValue()
    probe_contact = None
    if scenario.link.probe_radius is not None:
        probe_contact = ProximityProperties()
        mu = scenario.link.probe_friction
        probe_contact.AddProperty("material", "coulomb_friction", CoulombFriction(mu, mu))
        probe_contact.AddProperty("material", "point_contact_stiffness", 2e5)
        probe_contact.AddProperty("material", "hunt_crossley_dissipation", 5.0)
    damping_ratio = scenario.link.damping_ratio
    if damping_ratio is None:
        damping_ratio = default_damping_ratio(link, plant.time_step())
        if damping_ratio > DEFAULT_DAMPING_RATIO:
            warnings.warn(
                f"scenario {scenario.name!r}: link.damping_ratio not given; using {damping_ratio:.4g}, 1.25 × the "
                f"smallest stable value {minimum_stable_damping_ratio(link, plant.time_step()):.4g} for this link at "
                f"plant_config.time_step={plant.time_step()!r} s (the usual {DEFAULT_DAMPING_RATIO} would be unstable)",
                stacklevel=2,
            )
    try:
        link_model = AddFlexibleLink(
            plant,
            link,
            flange_frame=plant.GetFrameByName(scenario.arm.flange_frame, arm),
            X_FC0=X_FC0,
            num_segments=scenario.link.num_segments,
            joint_placement=scenario.link.joint_placement,
            node_joint=scenario.link.node_joint,
            damping_ratio=damping_ratio,
            probe_radius=scenario.link.probe_radius,
            probe_contact=probe_contact,
            name=_LINK_INSTANCE,
        )
    except ValueError as e:  # name the scenario's keys: the guard speaks of AddFlexibleLink's arguments
        raise ValueError(
            f"scenario {scenario.name!r}: link (damping_ratio={scenario.link.damping_ratio!r}, file "
            f"{scenario.link.file!r}, plant_config.time_step={plant.time_step()!r}): {e}"
        ) from None
    if scenario.table.enabled:
        table = scenario.table
        X_WS = table.X_WT.GetDeterministicValue()
        if table.is_plain_table():
            AddTable(plant, X_WT=X_WS @ RigidTransform([0.0, 0.0, -_TABLE_HALF_THICKNESS]))
        else:
            AddContactSurface(
                plant,
                X_WS=X_WS,
                shape=table.shape,
                radius=table.cylinder_radius,
                stiffness=1e6 if table.stiffness is None else table.stiffness,
                dissipation=table.dissipation,
                friction=table.friction,
                name="table",
            )
    plant.Finalize()

    control_plant = MakeControlPlant(scenario)
    q0 = initial_arm_positions(scenario, control_plant)
    plant.SetDefaultPositions(arm, q0)

    if scenario.estimator.selfweight == "tare":
        raise ValueError(
            f"scenario {scenario.name!r}: estimator.selfweight='tare' needs unloaded strains, which the station does "
            "not take; use 'model' (self-weight from the arm's kinematics) or 'none', or build the sensing yourself "
            "with AddFlexibleLinkSensing and feed the estimator's tare_strains input"
        )
    if scenario.gauges.seed not in (0, scenario.random_seed):
        raise ValueError(
            f"scenario {scenario.name!r}: gauges.seed={scenario.gauges.seed!r} differs from "
            f"random_seed={scenario.random_seed!r}, which seeds the gauges; set random_seed instead"
        )
    noise = dc.replace(scenario.gauges, seed=scenario.random_seed)
    sensing = AddSimulatedFlexibleLinkSensing(
        builder=builder,
        plant=plant,
        control_plant=control_plant,
        link_model=link_model,
        flange_frame=plant.GetFrameByName(scenario.arm.flange_frame, arm),
        X_FC0=X_FC0,
        gauges=noise,
        estimator=scenario.estimator,
        add_baselines=estimates != "flexdrake",
        add_flexdrake=estimates != "baseline",
        fused=scenario.estimator.dynamics == "static",  # the modal observer runs as its own system
        subtract_link_weight=True,
        imu=dc.replace(scenario.imu, seed=scenario.random_seed),
    )

    # The pose truth as a system ("systems"), with flexdrake's sensing also sampled at its gauge instants (what its
    # estimate is scored against) by the truth's own update. With "ports" none unless the recording draws at it
    # (the hanging weights): a leaf fed by the plant costs the simulator work at every step even unread (2.7 µs
    # measured in the main job); the plant's state is held at the gauge instants by C++ instead, for the caller
    # to compute the pose after the run.
    gauges = estimates != "baseline"
    pose_truth = None
    if truth == "systems" or (meshcat is not None and scenario.loads):
        chain = pose_chain_from_plant(plant, link_model.endpoint_frame)  # the compiled pose pass, where it exists
        sampled = scenario.estimator.sample_period if chain is not None and gauges and truth == "systems" else None
        pose_truth = builder.AddNamedSystem(
            "truth_endpoint", FramePoseTruth(plant, link_model.endpoint_frame, chain=chain, sample_period=sampled)
        )
        builder.Connect(plant.get_body_poses_output_port(), pose_truth.GetInputPort("body_poses"))
        if chain is not None:
            builder.Connect(plant.get_state_output_port(), pose_truth.GetInputPort("plant_state"))
    if gauges and truth == "ports":
        held = builder.AddNamedSystem(
            "truth_state_at_gauges",
            ZeroOrderHold(scenario.estimator.sample_period, plant.num_multibody_states()),
        )
        builder.Connect(plant.get_state_output_port(), held.get_input_port())
    # The probe's contact force as a system, unless the caller recovers it from logged ports and can
    # (`probe_contact_truth`): a Python leaf costs the simulator work at every step even when nothing reads it.
    logged = truth == "ports" and ProbeContactTruth.for_link(plant, link_model.model_instance) is not None
    if link_model.probe_geometry is not None and not logged:
        contact = builder.AddNamedSystem("truth_contact", ContactForceSensor(plant, link_model.probe_geometry))
        builder.Connect(plant.get_contact_results_output_port(), contact.get_input_port())
    if scenario.loads:
        loads = builder.AddNamedSystem("loads", HangingWeights(plant, link_model, scenario.loads))
        builder.Connect(loads.get_output_port(0), plant.get_applied_spatial_force_input_port())
    if meshcat is not None and sensing.sensing is None:
        raise ValueError(
            "BuildFlexibleArmStation: the recording draws flexdrake's estimate; estimates='baseline' "
            "builds none (pass meshcat=None)"
        )
    if meshcat is not None:
        # What the recording shows (docs: README "Recordings"): Drake's illustration of the plant (every model the
        # scenario adds: arm, link, table, ...), flexdrake's estimate (ghost and force arrow), the contact points,
        # the hanging weights; the camera on the work; Meshcat's world axes hidden unless asked for.
        rec = scenario.recording
        ApplyVisualizationConfig(
            scenario.visualization,
            builder,
            plant=plant,
            scene_graph=scene_graph,
            meshcat=meshcat,
            lcm=_in_process_lcm(),
        )
        estimator = endpoint = sensing.sensing  # FlexibleLinkSensing finds each port on the system that has it
        # The arrow draws the well-observed force: without the axial component while its σ is large (F_x, seen
        # only through the link's bend), which would otherwise swing it by tens of newtons on a straight link.
        observed = builder.AddNamedSystem("estimate_visualizer_force", WellObservedForce(max_std=2.0))
        builder.Connect(endpoint.GetOutputPort("F_Cno_W"), observed.GetInputPort("F_Cno_W"))
        builder.Connect(endpoint.GetOutputPort("X_WC0"), observed.GetInputPort("X_WC0"))
        builder.Connect(estimator.GetOutputPort("F_Cno_C0_std"), observed.GetInputPort("F_Cno_C0_std"))
        EstimateVisualizer.AddToBuilder(
            builder=builder,
            meshcat=meshcat,
            shape_port=estimator.GetOutputPort("shape_C0"),
            X_WC0_port=endpoint.GetOutputPort("X_WC0"),
            shape_arc_lengths=sensing.sensing.estimator.shape_arc_lengths,
            F_port=observed.GetOutputPort("F_Cno_W"),
            X_WCn_port=endpoint.GetOutputPort("X_WCn"),
            valid_port=estimator.GetOutputPort("valid"),
            publish_period=scenario.visualization.publish_period,
            radius=0.8 * link.outer_diameter,  # a sleeve 1.6 × the tube's radius: the link shows through it
            force_scale=rec.force_scale,
            deflection_scale=rec.ghost_deflection_scale,
            arrow_radius=0.009,
        )
        contacts = builder.AddNamedSystem(
            "contact_point_visualizer",
            ContactPointVisualizer(meshcat, publish_period=scenario.visualization.publish_period),
        )
        builder.Connect(plant.get_contact_results_output_port(), contacts.get_input_port())
        if scenario.loads:
            weights = builder.AddNamedSystem(
                "hanging_weight_visualizer",
                HangingWeightVisualizer(
                    meshcat, p_PB=paper.p_CnoB_Cn, publish_period=scenario.visualization.publish_period
                ),
            )
            builder.Connect(pose_truth.GetOutputPort("X_WF"), weights.GetInputPort("X_WP"))
            builder.Connect(builder.GetSubsystemByName("loads").GetOutputPort("mass"), weights.GetInputPort("mass"))
        meshcat.SetProperty("/Axes", "visible", rec.show_world_axes)
        # The camera: the scenario's, else beside the link at the start, on the side away from the arm's base.
        context = control_plant.CreateDefaultContext()
        control_plant.SetPositions(context, q0)
        X_WF = control_plant.CalcRelativeTransform(
            context, control_plant.world_frame(), control_plant.GetFrameByName(scenario.arm.flange_frame)
        )
        X_WC0_start = X_WF @ X_FC0
        middle = X_WC0_start @ np.array([link.length / 2.0, 0.0, 0.0])
        target = middle if rec.camera_target is None else np.asarray(rec.camera_target, dtype=float)
        if rec.camera_position is None:
            along = X_WC0_start.rotation().col(0).copy()
            along[2] = 0.0
            along = along / np.linalg.norm(along) if np.linalg.norm(along) > 1e-6 else np.array([1.0, 0.0, 0.0])
            side = np.cross([0.0, 0.0, 1.0], along)
            if side @ (scenario.arm.X_WB.GetDeterministicValue().translation() - middle) > 0:
                side = -side
            view = side + 0.25 * along + 0.55 * np.array([0.0, 0.0, 1.0])
            position = target + 1.3 * link.length * view / np.linalg.norm(view)
        else:
            position = np.asarray(rec.camera_position, dtype=float)
        meshcat.SetCameraPose(camera_in_world=position, target_in_world=target)
    return StationParts(
        plant=plant,
        arm=arm,
        link_model=link_model,
        control_plant=control_plant,
        sensing=sensing,
        q0=q0,
        X_FC0=X_FC0,
    )


def endpoint_truth(station: Diagram) -> FramePoseTruth:
    """The station's truth of X_WCn (`sim.truth.FramePoseTruth`): its `pose_vectors` turns logged plant positions
    (`plant.state`, `truth.plant_state_at_gauges`) into the poses of `truth.X_WCn_vector` after a run. A station
    built with `truth="ports"` has none as a system: one is made for it, on its plant's link endpoint frame Cn
    (the same pose pass, not part of the diagram)."""
    if station.HasSubsystemNamed("truth_endpoint"):
        return station.GetSubsystemByName("truth_endpoint")
    plant = station.GetSubsystemByName("plant")
    frame = plant.GetFrameByName(_ENDPOINT_FRAME, plant.GetModelInstanceByName(_LINK_INSTANCE))
    return FramePoseTruth(plant, frame, chain=pose_chain_from_plant(plant, frame))


def probe_contact_truth(station: Diagram) -> ProbeContactTruth | None:
    """The probe's contact force from logged C++ ports (`flexdrake.sim.truth.ProbeContactTruth`: the station's
    `plant.state` and `plant.link_generalized_contact_forces`), for a station with a probe whose link carries no
    other collision geometry; else None (log `truth.contact_force_W`)."""
    if not station.HasOutputPort("plant.link_generalized_contact_forces"):
        return None
    plant = station.GetSubsystemByName("plant")
    return ProbeContactTruth.for_link(plant, plant.GetModelInstanceByName(_LINK_INSTANCE))


def MakeFlexibleArmStation(
    scenario: Scenario, meshcat: Meshcat | None = None, *, estimates: str = "both", truth: str = "systems"
) -> Diagram:
    """The station Diagram for `scenario`, with the exported ports of the module docstring. `truth`: "systems"
    builds every truth port as a system (`truth.contact_force_W` and `truth.in_contact`: `sim.truth.
    ContactForceSensor`, evaluated in Python when read; `truth.X_WCn_at_gauges_vector`: the pose sampled by a
    Python update at every gauge instant); "ports" leaves out those that a caller recovers after the run from logged
    C++ ports (note 1 of the module docstring; what the runs do): the contact force where `probe_contact_truth` can
    recover it (else it builds the sensor), the pose (`truth.X_WCn`, `truth.X_WCn_vector`: `endpoint_truth`'s
    `pose_vectors` of the logged `plant.state`) unless a recording draws the hanging weights at it, and the sampled
    pose, for `truth.plant_state_at_gauges`."""
    builder = DiagramBuilder()
    parts = BuildFlexibleArmStation(builder, scenario, meshcat, estimates=estimates, truth=truth)
    plant, arm, sensing = parts.plant, parts.arm, parts.sensing
    name = plant.GetModelInstanceName(arm)
    builder.ExportInput(plant.get_actuation_input_port(arm), f"{name}.actuation")
    builder.ExportOutput(plant.get_state_output_port(arm), f"{name}.state")
    if sensing.sensing is not None:
        for port in ("X_WCn", "F_Cno_W", "J_WCn", "X_WC0", "X_C0Cn", "F_Cno_Cn", "F_Cno_C0", "shape_C0", "valid",
                     "F_Cno_C0_std", "residual_ratio", "gravity_C0"):  # fmt: skip
            builder.ExportOutput(sensing.sensing.GetOutputPort(port), f"flexdrake.{port}")
        if sensing.sensing.sensor is not None:  # the fused sensor's vector forms, C++ slices of its state
            for port in ("X_WCn_vector", "F_Cno_W_vector", "J_WCn_vector", "X_WC0_vector", "X_C0Cn_vector",
                         "F_Cno_Cn_vector", "F_Cno_C0_vector", "clamp_motion_used", "held_by_contact"):  # fmt: skip
                builder.ExportOutput(sensing.sensing.sensor.GetOutputPort(port), f"flexdrake.{port}")
        builder.ExportOutput(sensing.strains, "gauges.strains")
        builder.ExportOutput(sensing.strains_true, "gauges.strains_true")
    if sensing.rigid_baseline is not None:
        builder.ExportOutput(sensing.rigid_baseline.GetOutputPort("X_WCn"), "baseline.X_WCn")
        builder.ExportOutput(sensing.rigid_baseline.GetOutputPort("J_WCn"), "baseline.J_WCn")
        builder.ExportOutput(sensing.wrist_baseline.GetOutputPort("F_Cno_W"), "baseline.F_Cno_W")
        always_valid = builder.AddNamedSystem("baseline_valid", ConstantVectorSource([1.0]))
        builder.ExportOutput(always_valid.get_output_port(), "baseline.valid")
    if builder.HasSubsystemNamed("truth_endpoint"):
        pose_truth = builder.GetSubsystemByName("truth_endpoint")
        builder.ExportOutput(pose_truth.GetOutputPort("X_WF"), "truth.X_WCn")
        builder.ExportOutput(pose_truth.GetOutputPort("X_WF_vector"), "truth.X_WCn_vector")
        if pose_truth.HasOutputPort("X_WF_sampled_vector"):
            builder.ExportOutput(pose_truth.GetOutputPort("X_WF_sampled_vector"), "truth.X_WCn_at_gauges_vector")
    if builder.HasSubsystemNamed("truth_state_at_gauges"):
        held = builder.GetSubsystemByName("truth_state_at_gauges")
        builder.ExportOutput(held.get_output_port(), "truth.plant_state_at_gauges")
    if parts.link_model.probe_geometry is not None:
        if builder.HasSubsystemNamed("truth_contact"):
            contact = builder.GetSubsystemByName("truth_contact")
            builder.ExportOutput(contact.GetOutputPort("f_W"), "truth.contact_force_W")
            builder.ExportOutput(contact.GetOutputPort("in_contact"), "truth.in_contact")
        generalized = plant.get_generalized_contact_forces_output_port(parts.link_model.model_instance)
        builder.ExportOutput(generalized, "plant.link_generalized_contact_forces")
    if scenario.loads:
        builder.ExportOutput(builder.GetSubsystemByName("loads").GetOutputPort("mass"), "loads.mass")
    builder.ExportOutput(plant.get_state_output_port(), "plant.state")
    builder.ExportOutput(plant.get_contact_results_output_port(), "plant.contact_results")
    builder.ExportOutput(plant.get_body_poses_output_port(), "plant.body_poses")
    builder.ExportOutput(plant.get_reaction_forces_output_port(), "plant.reaction_forces")
    diagram = builder.Build()
    diagram.set_name(f"flexible_arm_station[{scenario.name}]")
    return diagram
