"""A test rig for the dynamic estimator against the simulator's truth: the link clamped horizontally to a cart that a
soft PD drives along world y (so the cart–link system rings after a stop, at ~3.3 Hz like the arm), a known force
applied at the tip (the truth), 1 µε gauges, Drake's Accelerometer and Gyroscope at {C0} through
`ClampMotionFromImu`, and both estimators (static `FlexibleLinkEstimator`, `DynamicLinkEstimator`) on the same
inputs."""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import AddMultibodyPlant, ExternallyAppliedSpatialForce, MultibodyPlantConfig
from pydrake.multibody.tree import PrismaticJoint, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource
from pydrake.systems.sensors import Accelerometer, Gyroscope

from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.sim.simulated_link import AddFlexibleLink, SolveLinkStaticEquilibrium
from flexdrake.sim.strain_gauges import GaugeNoiseConfig, StrainGaugeArray
from flexdrake.systems.clamp_motion import ClampMotionFromImu
from flexdrake.systems.dynamic_link_estimator import DynamicLinkEstimator
from flexdrake.systems.link_estimator import FlexibleLinkEstimator

PERIOD = 1e-3  # gauges, estimators and plant step (s)
CART_MASS = 5.0  # kg: with the link's 0.4 kg and the PD below, the cart–link system rings at ~3.3 Hz
CART_FREQUENCY = 3.3  # Hz
CART_DAMPING = 0.05


def minimum_jerk(t: float, start: float, duration: float, distance: float) -> tuple[float, float]:
    """Position and velocity of a minimum-jerk move of `distance` (m) over [start, start + duration]."""
    x = min(max((t - start) / duration, 0.0), 1.0)
    position = distance * (10 * x**3 - 15 * x**4 + 6 * x**5)
    velocity = distance * (30 * x**2 - 60 * x**3 + 30 * x**4) / duration if 0 < x < 1 else 0.0
    return position, velocity


class _CartDrive(LeafSystem):
    """PD force on the cart's prismatic joint toward a minimum-jerk move."""

    def __init__(self, plant, joint, move: tuple[float, float, float]) -> None:
        super().__init__()
        self._nx = plant.num_multibody_states()
        self._q, self._v = joint.position_start(), plant.num_positions() + joint.velocity_start()
        mass = CART_MASS + 0.4
        w = 2 * math.pi * CART_FREQUENCY
        self._kp, self._kd = mass * w * w, 2 * CART_DAMPING * mass * w
        self._move = move
        self._state = self.DeclareVectorInputPort("state", self._nx)
        self.DeclareVectorOutputPort("force", 1, self._calc)

    def _calc(self, context, out) -> None:
        x = self._state.Eval(context)
        position, velocity = minimum_jerk(context.get_time(), *self._move)
        out.SetAtIndex(0, self._kp * (position - x[self._q]) + self._kd * (velocity - x[self._v]))


class _TipForce(LeafSystem):
    """The known force f(t) (world, N) at the endpoint Cno: the truth the estimators are held to."""

    def __init__(self, link_model, force: Callable[[float], np.ndarray]) -> None:
        super().__init__()
        frame = link_model.endpoint_frame
        self._body = frame.body().index()
        self._p = frame.GetFixedPoseInBodyFrame().translation()
        self._force = force
        self.DeclareAbstractOutputPort(
            "force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc,
            prerequisites_of_calc={self.time_ticket()},
        )

    def _calc(self, context, value) -> None:
        applied = ExternallyAppliedSpatialForce()
        applied.body_index = self._body
        applied.p_BoBq_B = self._p
        applied.F_Bq_W = SpatialForce(np.zeros(3), self._force(context.get_time()))
        value.set_value([applied])


@dc.dataclass
class RigLog:
    t: np.ndarray
    true_force: np.ndarray
    """(T, 3) the applied tip force, world = {C0} axes (the cart translates only)."""
    static: np.ndarray
    """(T, 6) FlexibleLinkEstimator's F_Cno_C0."""
    modal: np.ndarray
    """(T, 6) DynamicLinkEstimator's F_Cno_C0."""
    modal_static: np.ndarray
    """(T, 6) DynamicLinkEstimator's F_Cno_C0_static."""
    cart_position: np.ndarray
    pose_static: np.ndarray
    pose_modal: np.ndarray
    valid: np.ndarray


def run_rig(
    *,
    duration: float,
    move: tuple[float, float, float] = (0.0, 1.0, 0.0),
    force: Callable[[float], np.ndarray] = lambda t: np.zeros(3),
    config: EstimatorConfig | None = None,
    num_segments: int = 8,
    noise: float = 1e-6,
    seed: int = 1,
    link: FlexibleLinkParams | None = None,
) -> RigLog:
    """Simulates the rig and logs both estimators at every gauge sample.

    move: (start, duration, distance) of the cart's minimum-jerk move (s, s, m) along world y.
    force: the tip force in the world (N) as a function of time.
    config: the modal estimator's config (inertia "imu" is forced); the static one gets the same with dynamics
        "static".
    num_segments: the simulated link's joints (8: its second mode at the gauges within 0.4 %, docs/simulation.md).
    """
    link = FlexibleLinkParams.paper_link() if link is None else link
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=PERIOD, discrete_contact_approximation="lagged"), builder
    )
    cart = plant.AddRigidBody("cart", SpatialInertia.SolidSphereWithMass(CART_MASS, 0.05))
    joint = plant.AddJoint(
        PrismaticJoint("cart_y", plant.world_frame(), cart.body_frame(), [0.0, 1.0, 0.0], damping=0.0)
    )
    plant.AddJointActuator("cart_y", joint)
    link_model = AddFlexibleLink(plant, link, flange_frame=cart.body_frame(), num_segments=num_segments)
    plant.Finalize()

    drive = builder.AddSystem(_CartDrive(plant, joint, move))
    builder.Connect(plant.get_state_output_port(), drive.get_input_port())
    builder.Connect(drive.get_output_port(), plant.get_actuation_input_port())
    tip = builder.AddSystem(_TipForce(link_model, force))
    builder.Connect(tip.get_output_port(), plant.get_applied_spatial_force_input_port())

    gauges = StrainGaugeArray.AddToBuilder(
        builder=builder,
        plant=plant,
        link_model=link_model,
        noise=GaugeNoiseConfig(seed=seed, white_noise_stddev=noise),
        sample_period=PERIOD,
    )
    g_C0 = np.asarray(plant.gravity_field().gravity_vector())  # {C0} has the world's axes
    gravity = builder.AddSystem(ConstantVectorSource(g_C0))
    X_BS = link_model.base_frame.GetFixedPoseInBodyFrame()
    accelerometer = builder.AddSystem(Accelerometer(link_model.base_body, X_BS, g_C0))
    gyroscope = builder.AddSystem(Gyroscope(link_model.base_body, X_BS))
    for sensor in (accelerometer, gyroscope):
        builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
        builder.Connect(plant.get_body_spatial_velocities_output_port(), sensor.get_body_velocities_input_port())
    builder.Connect(
        plant.get_body_spatial_accelerations_output_port(), accelerometer.get_body_accelerations_input_port()
    )
    motion = builder.AddSystem(ClampMotionFromImu(sample_period=PERIOD))
    builder.Connect(accelerometer.get_measurement_output_port(), motion.GetInputPort("specific_force"))
    builder.Connect(gyroscope.get_measurement_output_port(), motion.GetInputPort("angular_velocity"))
    builder.Connect(gravity.get_output_port(), motion.GetInputPort("gravity_C0"))

    modal_config = dc.replace(config or EstimatorConfig(), dynamics="modal", inertia="imu", sample_period=PERIOD)
    static_config = dc.replace(modal_config, dynamics="static")
    estimators = [
        builder.AddSystem(FlexibleLinkEstimator(link, config=static_config)),
        builder.AddSystem(DynamicLinkEstimator(link, config=modal_config)),
    ]
    for estimator in estimators:
        builder.Connect(gauges.GetOutputPort("strains"), estimator.GetInputPort("strains"))
        builder.Connect(gravity.get_output_port(), estimator.GetInputPort("gravity_C0"))
        builder.Connect(motion.GetOutputPort("clamp_motion"), estimator.GetInputPort("clamp_motion"))
    diagram = builder.Build()

    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(root)
    SolveLinkStaticEquilibrium(
        plant,
        plant_context,
        link_model,
        external_forces=tip.get_output_port().Eval(tip.GetMyContextFromRoot(root)),
    )
    simulator.Initialize()
    contexts = [e.GetMyContextFromRoot(root) for e in estimators]
    rows = {key: [] for key in ("t", "true", "static", "modal", "modal_static", "cart", "ps", "pm", "valid")}
    for k in range(round(duration / PERIOD) + 1):
        t = k * PERIOD
        simulator.AdvanceTo(t)
        rows["t"].append(t)
        rows["true"].append(force(t))
        rows["static"].append(estimators[0].GetOutputPort("F_Cno_C0").Eval(contexts[0]).get_coeffs().copy())
        rows["modal"].append(estimators[1].GetOutputPort("F_Cno_C0").Eval(contexts[1]).get_coeffs().copy())
        rows["modal_static"].append(
            estimators[1].GetOutputPort("F_Cno_C0_static").Eval(contexts[1]).get_coeffs().copy()
        )
        rows["cart"].append(plant.GetPositions(plant_context)[joint.position_start()])
        rows["ps"].append(estimators[0].GetOutputPort("X_C0Cn").Eval(contexts[0]).translation().copy())
        rows["pm"].append(estimators[1].GetOutputPort("X_C0Cn").Eval(contexts[1]).translation().copy())
        rows["valid"].append(estimators[1].GetOutputPort("valid").Eval(contexts[1])[0])
    a = {key: np.array(value) for key, value in rows.items()}
    return RigLog(
        t=a["t"],
        true_force=a["true"],
        static=a["static"],
        modal=a["modal"],
        modal_static=a["modal_static"],
        cart_position=a["cart"],
        pose_static=a["ps"],
        pose_modal=a["pm"],
        valid=a["valid"],
    )
