"""The simulated case in one call: virtual gauges on the simulated link, flexdrake's sensing, and the baselines.

`AddSimulatedFlexibleLinkSensing` takes the simulation plant (arm + flexible link, finalised, in `builder`) and an
arm-only control plant, and adds

    plant state ──> StrainGaugeArray ──strains──> AddFlexibleLinkSensing (estimator → endpoint)
    arm state ──> Demultiplexer (q | v) ──q────────^
                                        ──q──> RigidLinkBaseline ──X_WC0──> WristForceTorqueBaseline
                                                   plant reaction_forces ──────^

With `fused=True` no gauge system is built: the one `FlexibleLinkSensor` reads the plant's state (one input,
`PlantStateReadout`), takes the gauges' noise-free strains K_ε x and the arm's q (and v) out of it and applies the
gauges' non-idealities in its own update (its `gauge_readings` are then the gauge readings:
`SimulatedFlexibleLinkSensing.strains` in either case).

The estimators see the gauge readings and q only, as they would in a laboratory; the baselines are what a user
without flexdrake would have (straight-link kinematics, a wrist force/torque sensor at {C0}).
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Callable

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, ModelInstanceIndex
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import Demultiplexer, LinearSystem
from pydrake.systems.sensors import Accelerometer, Gyroscope

from flexdrake.core.checks import plant_steps_per_sample
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.joint_motion import JointMotionReadout
from flexdrake.sim.imu import (
    ImuNoise,
    ImuNoiseConfig,
    accelerometer_sampling_problem,
    imu_readout,
    is_noise_free,
)
from flexdrake.sim.simulated_link import FlexibleLinkModel
from flexdrake.sim.strain_gauges import GaugeNoiseConfig, StrainGaugeArray, gauge_bridges
from flexdrake.systems.baselines import RigidLinkBaseline, WristForceTorqueBaseline
from flexdrake.systems.clamp_motion import ClampMotionFromImu, ClampMotionFromJoints
from flexdrake.systems.link_sensor import PlantStateReadout
from flexdrake.systems.sensing import AddFlexibleLinkSensing, FlexibleLinkSensing

__all__ = [
    "ALPHA_FILTER_TIME_CONSTANT",
    "GYRO_PREFILTER_TIME_CONSTANT",
    "JOINTS_FILTER_TIME_CONSTANT",
    "AddIdealImu",
    "AddSimulatedFlexibleLinkSensing",
    "SimulatedFlexibleLinkSensing",
]

GYRO_PREFILTER_TIME_CONSTANT = 0.005
"""s: the IMU's ω is low-passed (first order, this time constant, at the gauges' period) before
`ClampMotionFromImu` differentiates it, so that α sees a second-order filter (docs/math.md section 3.8)."""
JOINTS_FILTER_TIME_CONSTANT = 0.01
"""s: the low-pass on the joints' v̇ (`ClampMotionFromJoints`' default), the fused sensor's joint readout alike."""
ALPHA_FILTER_TIME_CONSTANT = 0.005
"""s: the low-pass on the difference of ω (`ClampMotionFromImu`'s default), the fused sensor's IMU readout alike."""


@dc.dataclass(frozen=True, eq=False)
class SimulatedFlexibleLinkSensing:
    """The systems that `AddSimulatedFlexibleLinkSensing` added, already connected."""

    gauges: StrainGaugeArray | None
    """The virtual gauges: plant state → `strains` (with non-idealities), `strains_true` (None with
    add_flexdrake=False, and with the fused sensor, which reads the plant's state and takes the gauges' readings
    in its own update: `strains` and `strains_true` below are then its ports)."""
    arm_position: Demultiplexer | None
    """Splits the arm instance's state [q; v]; output 0 is q (the estimator's and baselines' `arm_position`). None
    where nothing reads q alone (the fused sensor reading [q; v] for its clamp motion, no baselines): every system
    costs the simulator work at every step."""
    sensing: FlexibleLinkSensing | None
    """flexdrake's estimator, endpoint and gravity hold, or its fused sensor (`FlexibleLinkSensing`; None with
    add_flexdrake=False)."""
    rigid_baseline: RigidLinkBaseline | None
    """Straight-link kinematics on the same q (with add_baselines=True, else None)."""
    wrist_baseline: WristForceTorqueBaseline | None
    """Wrist force/torque sensor at {C0} moved to the straight link's endpoint (with add_baselines=True)."""
    strains: OutputPort | None = None
    """The gauge readings as the hardware delivers them, held from each sample (3·N_e): the gauges' `strains`, or
    with the fused sensor its `gauge_readings` (it takes the readings itself: `gauges` is then None). None with
    add_flexdrake=False."""
    strains_true: OutputPort | None = None
    """The same samples without non-idealities (the gauges' `strains_true`, or the fused sensor's
    `gauge_strains_true`); None with add_flexdrake=False."""


def _check_position_order(plant: MultibodyPlant, arm: ModelInstanceIndex, control_plant: MultibodyPlant) -> None:
    """Raises ValueError unless the arm instance's q (as the plant's state port orders it) is control_plant's q."""
    arm_name = plant.GetModelInstanceName(arm)
    if plant.num_positions(arm) != control_plant.num_positions():
        raise ValueError(
            f"AddSimulatedFlexibleLinkSensing: the arm instance {arm_name!r} has {plant.num_positions(arm)} "
            f"positions but control_plant has {control_plant.num_positions()}; the control plant must hold that "
            "arm alone"
        )
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(arm)]
    starts = sorted(
        i for joint in joints for i in range(joint.position_start(), joint.position_start() + joint.num_positions())
    )
    offset = {index: k for k, index in enumerate(starts)}  # plant q index -> index in the instance's q
    for joint in joints:
        if joint.num_positions() == 0:
            continue
        if not control_plant.HasJointNamed(joint.name()):
            raise ValueError(
                f"AddSimulatedFlexibleLinkSensing: control_plant has no joint named {joint.name()!r} of the arm "
                f"instance {arm_name!r}"
            )
        control_start = control_plant.GetJointByName(joint.name()).position_start()
        if offset[joint.position_start()] != control_start:
            raise ValueError(
                f"AddSimulatedFlexibleLinkSensing: joint {joint.name()!r} is position {offset[joint.position_start()]}"
                f" of {arm_name!r} but position {control_start} of control_plant; build both from the same model"
            )


def _add_clamp_motion(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    link_model: FlexibleLinkModel,
    control_plant: MultibodyPlant,
    control_flange: Frame,
    X_FC0: RigidTransform,
    arm: ModelInstanceIndex,
    estimator: EstimatorConfig,
    *,
    name: str,
    imu: ImuNoiseConfig,
) -> ClampMotionFromImu | ClampMotionFromJoints | None:
    """The source of the clamp's motion that `estimator.inertia` names (None for "none"), its inputs connected but
    the IMU's `gravity_C0`. The IMU: Drake's `Accelerometer` and `Gyroscope` on the link's base body, with the sensor
    frame at {C0}, followed by `ImuNoise` (bias and white noise, sampled at the gauges' period) unless `imu` is
    ideal, the gyro pre-filter and `ClampMotionFromImu`: all Drake C++ systems, no Python per sample. The joints'
    source is a Python LeafSystem (one update per sample: it needs the control plant's kinematics)."""
    if estimator.inertia == "joints":
        source = builder.AddNamedSystem(
            f"{name}_clamp_motion",
            ClampMotionFromJoints(
                control_plant,
                flange_frame=control_flange,
                X_FC0=X_FC0,
                sample_period=estimator.sample_period,
                filter_time_constant=JOINTS_FILTER_TIME_CONSTANT,
            ),
        )
        builder.Connect(plant.get_state_output_port(arm), source.GetInputPort("arm_state"))
        return source
    if estimator.inertia == "imu":
        specific_force, angular_velocity = AddIdealImu(builder, plant, link_model, name)
        source = builder.AddNamedSystem(
            f"{name}_clamp_motion",
            ClampMotionFromImu(sample_period=estimator.sample_period, filter_time_constant=ALPHA_FILTER_TIME_CONSTANT),
        )
        if not is_noise_free(imu):  # an ideal IMU needs no noise system
            noise = builder.AddNamedSystem(f"{name}_imu_noise", ImuNoise(imu, sample_period=estimator.sample_period))
            builder.Connect(specific_force, noise.GetInputPort("specific_force_true"))
            builder.Connect(angular_velocity, noise.GetInputPort("angular_velocity_true"))
            specific_force = noise.GetOutputPort("specific_force")
            angular_velocity = noise.GetOutputPort("angular_velocity")
        if GYRO_PREFILTER_TIME_CONSTANT > 0:  # ω low-passed before its filtered difference: α's filter is 2nd order
            a = math.exp(-estimator.sample_period / GYRO_PREFILTER_TIME_CONSTANT)
            prefilter = builder.AddNamedSystem(
                f"{name}_gyro_prefilter",
                LinearSystem(  # y_k = x_(k+1) = a x_k + (1 − a) ω_k: the filtered ω of this sample, no extra delay
                    a * np.eye(3), (1 - a) * np.eye(3), a * np.eye(3), (1 - a) * np.eye(3), estimator.sample_period
                ),
            )
            builder.Connect(angular_velocity, prefilter.get_input_port())
            angular_velocity = prefilter.get_output_port()
        builder.Connect(specific_force, source.GetInputPort("specific_force"))
        builder.Connect(angular_velocity, source.GetInputPort("angular_velocity"))
        return source
    return None


def AddIdealImu(
    builder: DiagramBuilder, plant: MultibodyPlant, link_model: FlexibleLinkModel, name: str = "flexible_link"
) -> tuple[OutputPort, OutputPort]:
    """Adds Drake's `Accelerometer` and `Gyroscope` on the link's base body with the sensor frame at {C0}
    (`{name}_accelerometer`, `{name}_gyroscope`, wired to the finalised `plant`'s body poses, velocities and
    accelerations); returns their measurement ports: the specific force a − g and ω at C0, in {C0}, ideal."""
    X_BS = link_model.base_frame.GetFixedPoseInBodyFrame()
    body = link_model.base_body
    accelerometer = builder.AddNamedSystem(
        f"{name}_accelerometer", Accelerometer(body, X_BS, plant.gravity_field().gravity_vector())
    )
    gyroscope = builder.AddNamedSystem(f"{name}_gyroscope", Gyroscope(body, X_BS))
    for sensor in (accelerometer, gyroscope):
        builder.Connect(plant.get_body_poses_output_port(), sensor.get_body_poses_input_port())
        builder.Connect(plant.get_body_spatial_velocities_output_port(), sensor.get_body_velocities_input_port())
    builder.Connect(
        plant.get_body_spatial_accelerations_output_port(), accelerometer.get_body_accelerations_input_port()
    )
    return accelerometer.get_measurement_output_port(), gyroscope.get_measurement_output_port()


def _add_flexdrake(
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    control_plant: MultibodyPlant,
    link_model: FlexibleLinkModel,
    control_flange: Frame,
    X_FC0: RigidTransform,
    arm: ModelInstanceIndex,
    arm_q: Callable[[], OutputPort],
    gauges: GaugeNoiseConfig | None,
    estimator: EstimatorConfig,
    shape_arc_lengths: np.ndarray | None,
    fused: bool,
    prefix: str,
    imu: ImuNoiseConfig,
) -> tuple[StrainGaugeArray | None, FlexibleLinkSensing]:
    """The gauges, the clamp-motion source and flexdrake's sensing, wired (`AddSimulatedFlexibleLinkSensing`). The
    fused sensor reads the plant's state itself (strains, q and v out of it: `PlantStateReadout`) and applies the
    gauges' non-idealities in its update: no gauge system then (returned as None)."""
    gauge_array = plant_readout = bridges = None
    if fused:
        strain_readout = link_model.strain_readout(plant)
        plant_readout = PlantStateReadout.for_model_instance(plant, arm, strain_readout)
        bridges = gauge_bridges(GaugeNoiseConfig() if gauges is None else gauges, len(strain_readout),
                                estimator.sample_period)  # fmt: skip
    else:
        gauge_array = StrainGaugeArray.AddToBuilder(
            builder=builder, plant=plant, link_model=link_model, noise=gauges, sample_period=estimator.sample_period
        )
    readout = motion = joint_motion = None
    by_difference = False
    if fused and estimator.inertia == "joints":  # the fused sensor differentiates the joints itself
        joint_motion = JointMotionReadout(
            sample_period=estimator.sample_period, filter_time_constant=JOINTS_FILTER_TIME_CONSTANT
        )
    elif fused and estimator.inertia == "imu":  # the fused sensor simulates the IMU itself: no systems per sample
        readout = imu_readout(
            imu,
            sample_period=estimator.sample_period,
            alpha_filter_time_constant=ALPHA_FILTER_TIME_CONSTANT,
            gyro_prefilter_time_constant=GYRO_PREFILTER_TIME_CONSTANT,
        )
        # v̇ as the difference of two samples' v, no acceleration port to read: the plant's v̇ itself when sampled at
        # every plant step, the mean accelerometer's (`ImuNoiseConfig.accelerometer_sampling`) at any whole number.
        m = plant_steps_per_sample(estimator.sample_period, plant.time_step())
        mean = imu.accelerometer_sampling == "mean"
        by_difference = not readout.aligned and m is not None and (m == 1 or mean)
    else:
        motion = _add_clamp_motion(
            builder, plant, link_model, control_plant, control_flange, X_FC0, arm, estimator, name=prefix, imu=imu
        )
    sensing = AddFlexibleLinkSensing(
        builder=builder,
        link=link_model.link,
        control_plant=control_plant,
        flange_frame=control_flange,
        X_FC0=X_FC0,
        # The fused sensor reads the gauges at its own (the gauges') instants: strains and q of one plant state.
        strains_port=None if fused else gauge_array.GetOutputPort("strains"),
        arm_position_port=None if fused else arm_q(),
        config=estimator,
        saturation_limit=None if gauges is None else gauges.saturation_limit,
        shape_arc_lengths=shape_arc_lengths,
        clamp_motion_port=None if motion is None else motion.GetOutputPort("clamp_motion"),
        name=prefix,
        fused=fused,
        imu_readout=readout,
        arm_state_port=None,
        arm_acceleration_port=None
        if readout is None or by_difference
        else plant.get_generalized_acceleration_output_port(arm),
        imu_vdot_step=plant.time_step() if by_difference else None,
        joint_motion=joint_motion,
        gauge_bridges=bridges,
        plant_state_port=plant.get_state_output_port() if fused else None,
        plant_state_readout=plant_readout,
    )
    if isinstance(motion, ClampMotionFromImu):  # the IMU's a_C0 = m + g_C0 with the estimator's own gravity
        builder.Connect(sensing.gravity_C0_port(), motion.GetInputPort("gravity_C0"))
    return gauge_array, sensing


def AddSimulatedFlexibleLinkSensing(
    *,
    builder: DiagramBuilder,
    plant: MultibodyPlant,
    control_plant: MultibodyPlant,
    link_model: FlexibleLinkModel,
    flange_frame: Frame,
    X_FC0: RigidTransform | None = None,
    gauges: GaugeNoiseConfig | None = None,
    estimator: EstimatorConfig | None = None,
    add_baselines: bool = True,
    subtract_link_weight: bool = True,
    shape_arc_lengths: np.ndarray | None = None,
    fused: bool = False,
    add_flexdrake: bool = True,
    imu: ImuNoiseConfig | None = None,
) -> SimulatedFlexibleLinkSensing:
    """Adds gauges, flexdrake's sensing and (optionally) the baselines for `link_model`, and wires them.

    Args:
        builder: the builder holding the finalised `plant`.
        plant: the simulation plant: the arm and the flexible link (`AddFlexibleLink`), finalised.
        control_plant: the arm alone, finalised, with the same joints as the arm (same q order).
        link_model: the simulated link, clamped to a frame fixed to `flange_frame`.
        flange_frame: the arm's flange frame F in `plant` (the control plant's frame of the same name is used for
            the kinematics); its model instance is the arm.
        X_FC0: pose of {C0} in F; computed from `plant` if None (the link must then be welded to F's body).
        gauges: the gauges' non-idealities; ideal gauges if None.
        estimator: the estimator's settings (`EstimatorConfig()` if None); its sample period is the gauges'.
        add_baselines: also add `RigidLinkBaseline` and `WristForceTorqueBaseline`.
        subtract_link_weight: the wrist baseline removes the straight link's static weight (an F/T sensor's tare
            for a known tool).
        shape_arc_lengths: arc lengths of the estimator's `shape_C0` (its default if None).
        fused: flexdrake's sensing as one `FlexibleLinkSensor` instead of the separate systems: it samples the
            gauges' noise-free read-out and q of the same instant and applies the gauges' non-idealities itself,
            one Python update per sample (the readings: `strains` of the result).
        add_flexdrake: add the gauges and flexdrake's sensing (False: the baselines alone, e.g. for a baseline run
            that should not pay for flexdrake's chain).
        imu: the IMU's noise and bias (`flexdrake.sim.imu.ImuNoiseConfig`), read with `estimator.inertia` "imu";
            an ideal IMU if None (its accelerometer sampling "mean"). With `fused`, the sensor simulates the IMU
            itself from the arm's q, v and v̇ (`FlexibleLinkSensor(imu_from_kinematics=True)`): v̇ as the difference
            of two samples' v (`imu_vdot_step`, no acceleration port read) when the sample period is the plant's
            step (the plant's v̇ itself) or, with `imu.accelerometer_sampling` "mean", any whole number of its steps
            (their mean); else, "instant", from the plant's generalized-acceleration port. The separate systems
            (not `fused`) sample Drake's `Accelerometer` at instants: "mean" over more than one plant step is
            refused there.

    The estimator is told the gauges' full scale (`gauges.saturation_limit`), as a laboratory knows its
    amplifier's range, so that over-range readings are dropped rather than taken at face value.

    Raises:
        ValueError: if the plants, instances or frames do not fit together, or the IMU's accelerometer sampling
            cannot be simulated here (the message names which).
    """
    estimator = EstimatorConfig() if estimator is None else estimator
    imu = ImuNoiseConfig() if imu is None else imu  # ideal, its accelerometer's sampling the default "mean"
    if not plant.is_finalized() or not control_plant.is_finalized():
        raise ValueError("AddSimulatedFlexibleLinkSensing: plant and control_plant must both be finalised")
    if add_flexdrake and estimator.inertia == "imu":
        problem = accelerometer_sampling_problem(
            imu, sample_period=estimator.sample_period, plant_step=plant.time_step(), fused=fused,
            keys=("estimator.sample_period", "plant.time_step()", "fused=True"),
        )  # fmt: skip
        if problem is not None:
            raise ValueError(f"AddSimulatedFlexibleLinkSensing: {problem}")
    arm = flange_frame.model_instance()
    arm_name = plant.GetModelInstanceName(arm)
    if not control_plant.HasFrameNamed(flange_frame.name()):
        raise ValueError(
            f"AddSimulatedFlexibleLinkSensing: flange_frame={flange_frame.name()!r} is not a frame of control_plant"
        )
    _check_position_order(plant, arm, control_plant)
    if X_FC0 is None:
        parent = link_model.base_weld.frame_on_parent()
        if parent.body().index() != flange_frame.body().index():
            raise ValueError(
                f"AddSimulatedFlexibleLinkSensing: the link is welded to {parent.scoped_name()!r}, which is not "
                f"fixed to {flange_frame.scoped_name()!r}; pass X_FC0 explicitly"
            )
        X_FC0 = plant.CalcRelativeTransform(plant.CreateDefaultContext(), flange_frame, link_model.base_frame)
    prefix = plant.GetModelInstanceName(link_model.model_instance)

    split_holder: list[Demultiplexer] = []

    def arm_q():
        """Output 0 (q) of the arm's state split, built on first use."""
        if not split_holder:
            split = builder.AddNamedSystem(
                f"{arm_name}_position", Demultiplexer([plant.num_positions(arm), plant.num_velocities(arm)])
            )
            builder.Connect(plant.get_state_output_port(arm), split.get_input_port())
            split_holder.append(split)
        return split_holder[0].get_output_port(0)

    control_flange = control_plant.GetFrameByName(flange_frame.name())
    gauge_array = sensing = strains = strains_true = None
    if add_flexdrake:
        gauge_array, sensing = _add_flexdrake(
            builder, plant, control_plant, link_model, control_flange, X_FC0, arm, arm_q, gauges, estimator,
            shape_arc_lengths, fused, prefix, imu=imu,
        )  # fmt: skip
        readings = sensing.sensor if fused else gauge_array
        strains = readings.GetOutputPort("gauge_readings" if fused else "strains")
        strains_true = readings.GetOutputPort("gauge_strains_true" if fused else "strains_true")
    rigid = wrist = None
    if add_baselines:
        rigid = builder.AddNamedSystem(
            f"{prefix}_rigid_baseline",
            RigidLinkBaseline(control_plant, flange_frame=control_flange, X_FC0=X_FC0, link=link_model.link),
        )
        builder.Connect(arm_q(), rigid.get_arm_position_input_port())
        wrist = WristForceTorqueBaseline.AddToBuilder(
            builder=builder,
            plant=plant,
            link=link_model.link,
            link_base_frame=link_model.base_frame,
            X_WC0_port=rigid.GetOutputPort("X_WC0"),
            subtract_link_weight=subtract_link_weight,
            name=f"{prefix}_wrist_ft",
        )
    return SimulatedFlexibleLinkSensing(
        gauges=gauge_array,
        arm_position=split_holder[0] if split_holder else None,
        sensing=sensing,
        rigid_baseline=rigid,
        wrist_baseline=wrist,
        strains=strains,
        strains_true=strains_true,
    )
