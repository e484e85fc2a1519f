"""One call that wires flexdrake's sensing for any arm, from a strains port and a q port.

`AddFlexibleLinkSensing` needs no simulation: the strains may come from simulated gauges
(`flexdrake.station.simulated_sensing.AddSimulatedFlexibleLinkSensing` wires those) or from a hardware driver, and
q from the arm's state. It adds

    strains ──────────────────> FlexibleLinkEstimator ──X_C0Cn, F_Cno_C0──> FlexibleEndpoint ──> X_WCn, F_Cno_W, J_WCn
    arm_position (q) ─────────────────────────────────────────────────────────^
    FlexibleEndpoint.gravity_C0 ──> InitializedZeroOrderHold ──> FlexibleLinkEstimator.gravity_C0   ("model" only)

or, with `fused=True`, the one system `FlexibleLinkSensor` (the same maths, one update per gauge sample, every output
a controller reads served from state: the lean chain; the strains port must then read the gauges at the sample
instants, e.g. `StrainGaugeArray.strains_now`).

The zero-order hold samples gravity at the gauges' instants (and at initialisation, so that it never reads zero),
so the estimator's two inputs change together and it computes once per gauge sample. (Without it the arm's q, and so
gravity in {C0}, would change at every plant step and at another point of the step than the gauges' strains, and
the estimate would be recomputed at each change.)
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import DiagramBuilder, OutputPort

from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.gauge_bridges import GaugeBridges
from flexdrake.core.imu_readout import ImuReadout
from flexdrake.core.joint_motion import JointMotionReadout
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.systems.dynamic_link_estimator import DynamicLinkEstimator
from flexdrake.systems.endpoint import FlexibleEndpoint
from flexdrake.systems.link_estimator import FlexibleLinkEstimator
from flexdrake.systems.link_sensor import FlexibleLinkSensor, PlantStateReadout
from flexdrake.systems.primitives import InitializedZeroOrderHold

__all__ = ["AddFlexibleLinkSensing", "FlexibleLinkSensing"]


@dc.dataclass(frozen=True, eq=False)
class FlexibleLinkSensing:
    """The systems that `AddFlexibleLinkSensing` added, already connected. With `fused=True`, `estimator`,
    `endpoint` and `sensor` are the one `FlexibleLinkSensor`, which has the output ports of both."""

    estimator: FlexibleLinkEstimator | DynamicLinkEstimator | FlexibleLinkSensor
    """strains [, gravity_C0] → X_C0Cn, F_Cno_Cn, F_Cno_C0, shape_C0, valid, F_Cno_C0_std (the modal observer's,
    `DynamicLinkEstimator`, with config.dynamics "modal")."""
    endpoint: FlexibleEndpoint | FlexibleLinkSensor
    """arm_position, X_C0Cn, F_Cno_C0 → X_WC0, X_WCn, F_Cno_W, J_WCn, gravity_C0."""
    X_FC0: RigidTransform
    """Pose of {C0} in the flange frame F (a copy)."""
    gravity_hold: InitializedZeroOrderHold | None
    """Samples the endpoint's gravity_C0 for the estimator at the gauges' instants (selfweight="model", separate
    systems); None otherwise."""
    sensor: FlexibleLinkSensor | None = None
    """The fused system (`fused=True`), else None."""

    def gravity_C0_port(self) -> OutputPort:
        """Gravity in {C0} as the estimator uses it: held at the gauge instants with "model" (the fused sensor's
        is its state), else the endpoint's (m/s², size 3)."""
        if self.gravity_hold is not None:
            return self.gravity_hold.get_output_port()
        return self.endpoint.GetOutputPort("gravity_C0")

    def GetOutputPort(self, name: str) -> OutputPort:
        """The output port `name` of whichever system provides it (the estimator's, else the endpoint's;
        `gravity_C0` as `gravity_C0_port`)."""
        if name == "gravity_C0":
            return self.gravity_C0_port()
        if self.estimator.HasOutputPort(name):
            return self.estimator.GetOutputPort(name)
        return self.endpoint.GetOutputPort(name)


def _motion_wiring_problem(
    config, fused, clamp_motion_port, imu_readings_port, imu_readout, arm_position_port, arm_state_port,
    arm_acceleration_port, joint_motion, imu_vdot_step=None, arm_from_plant_state=False,
) -> str | None:  # fmt: skip
    """The first way these ports and readouts do not fit together, as one line (`AddFlexibleLinkSensing`'s rules
    for where the clamp's motion comes from), or None. `arm_from_plant_state`: the sensor reads the arm from the
    plant's state (`plant_state_readout`), so neither arm port is taken."""
    inertia = config.inertia
    in_sensor = imu_readout is not None or joint_motion is not None
    if in_sensor and not fused:
        return "imu_readout and joint_motion need fused=True (the motion computed in the fused sensor's update)"
    if imu_readout is not None and inertia != "imu":
        return f"imu_readout needs config.inertia='imu'; got {inertia!r}"
    if joint_motion is not None and inertia != "joints":
        return f"joint_motion needs config.inertia='joints'; got {inertia!r}"
    if arm_acceleration_port is not None and imu_vdot_step is not None:
        return "arm_acceleration_port or imu_vdot_step (v̇ by difference), not both"
    kinematic = arm_acceleration_port is not None or imu_vdot_step is not None  # the IMU's readings computed
    if imu_readout is not None and (imu_readings_port is None) == (not kinematic):
        return (
            "imu_readout needs exactly one of imu_readings_port (the IMU's readings) or arm_acceleration_port (or "
            "imu_vdot_step)"
        )
    if imu_readout is None and (imu_readings_port is not None or kinematic):
        return "imu_readings_port, arm_acceleration_port and imu_vdot_step need an imu_readout"
    reads_state = joint_motion is not None or kinematic
    if arm_from_plant_state:
        if arm_state_port is not None or arm_position_port is not None:
            return "arm_position_port and arm_state_port are not taken: the sensor reads the arm from plant_state_port"
    elif reads_state and (arm_state_port is None or arm_position_port is not None):
        return "the sensor computing the clamp's motion from the arm reads arm_state_port [q; v], not arm_position_port"
    elif not reads_state and (arm_state_port is not None or arm_position_port is None):
        return (
            "arm_position_port (q) is required, and arm_state_port only with joint_motion, arm_acceleration_port or "
            "imu_vdot_step"
        )
    if in_sensor and clamp_motion_port is not None:
        return "clamp_motion_port is not taken when the fused sensor computes the clamp's motion itself"
    if not in_sensor and (clamp_motion_port is None) != (inertia == "none"):
        return f"config.inertia={inertia!r} " + (
            "needs clamp_motion_port" if clamp_motion_port is None else "takes no clamp_motion_port"
        )
    return None


def AddFlexibleLinkSensing(
    *,
    builder: DiagramBuilder,
    link: FlexibleLinkParams,
    control_plant: MultibodyPlant,
    flange_frame: Frame,
    X_FC0: RigidTransform,
    strains_port: OutputPort | None,
    arm_position_port: OutputPort | None,
    config: EstimatorConfig | None = None,
    saturation_limit: float | None = None,
    shape_arc_lengths: np.ndarray | None = None,
    tare_strains: np.ndarray | None = None,
    clamp_motion_port: OutputPort | None = None,
    name: str = "flexible_link",
    fused: bool = False,
    imu_readings_port: OutputPort | None = None,
    imu_readout: ImuReadout | None = None,
    arm_state_port: OutputPort | None = None,
    arm_acceleration_port: OutputPort | None = None,
    joint_motion: JointMotionReadout | None = None,
    gauge_bridges: GaugeBridges | None = None,
    imu_vdot_step: float | None = None,
    plant_state_port: OutputPort | None = None,
    plant_state_readout: PlantStateReadout | None = None,
) -> FlexibleLinkSensing:
    """Adds `FlexibleLinkEstimator` and `FlexibleEndpoint` (and the gravity hold for "model") and connects them;
    or, with `fused`, one `FlexibleLinkSensor`.

    Args:
        builder: the diagram builder.
        link: the link and its gauge stations.
        control_plant: the arm alone, finalised (kinematics and gravity; any arm model).
        flange_frame: the frame F of `control_plant` that the link's base {C0} is fixed to.
        X_FC0: pose of {C0} in F.
        strains_port: [ε_α, ε_y, ε_z] per station, size 3·N_e (dimensionless), e.g. `StrainGaugeArray.strains`.
        arm_position_port: q of `control_plant` (rad), size control_plant.num_positions(); None when the fused
            sensor computes the clamp's motion from the arm (`arm_state_port` below).
        config: the estimator's settings (`EstimatorConfig()` if None); `sample_period` is the gauges' period.
        saturation_limit: the gauges' full scale (strain), so that over-range readings are dropped rather than
            taken at face value; None if unknown.
        shape_arc_lengths, tare_strains: see `FlexibleLinkEstimator`.
        clamp_motion_port: [a_C0, ω, α] of {C0} in {C0} (size 9, e.g. `ClampMotionFromImu`/`FromJoints`), required
            when `config.inertia` is not "none" (the body-force model, docs/math.md section 3.8).
        name: prefix of the added systems' names (`{name}_estimator`, `{name}_endpoint`, `{name}_gravity_hold`;
            `{name}_sensor` with `fused`).
        fused: one `FlexibleLinkSensor` instead of the separate systems: one Python update per gauge sample, the
            estimate of the update's instant (see its docstring for the timing: `strains_port` should read the
            gauges at the sample instants, as `StrainGaugeArray.strains_now` does; a held port such as
            `StrainGaugeArray.strains` would be one sample old there).
        imu_readings_port, imu_readout: with `fused` and `config.inertia` "imu", instead of `clamp_motion_port`:
            the IMU's [m; ω] at C0 in {C0} (size 6, e.g. Drake's `Accelerometer` and `Gyroscope` multiplexed) and
            how the sensor turns them into the clamp's motion in its own update (`FlexibleLinkSensor`'s `imu`).
        arm_state_port, arm_acceleration_port: in simulation, with `imu_readout` and no `imu_readings_port`: the
            arm's [q; v] (instead of `arm_position_port`, which is then None) and v̇ (the plant's), from which the
            sensor computes the IMU's ideal readings itself (`FlexibleLinkSensor`'s `imu_from_kinematics`).
        joint_motion: with `fused` and `config.inertia` "joints", instead of `clamp_motion_port`: the clamp's motion
            from the joints in the sensor's own update (`FlexibleLinkSensor`'s `joint_motion`), reading
            `arm_state_port` [q; v] instead of `arm_position_port`.
        gauge_bridges: with `fused`, in simulation: `strains_port` carries the noise-free strains (e.g.
            `StrainGaugeArray(sampled_by_consumer=True).strains_true_now`) and the sensor applies the gauges'
            non-idealities in its own update (`FlexibleLinkSensor`'s `gauge_bridges`; the readings are its
            `gauge_readings`).
        imu_vdot_step: in simulation, with `imu_readout` and `arm_state_port`, instead of `arm_acceleration_port`
            when `config.sample_period` is a whole number of the plant's discrete step: that step (s), v̇ by the
            difference of two samples' v (`FlexibleLinkSensor`'s `imu_vdot_step`: at one step per sample the same
            motion, at more a mean accelerometer's, without the plant's acceleration kinematics).
        plant_state_port, plant_state_readout: in simulation, with `fused`: the simulation plant's state and how
            the sensor reads the gauges' noise-free strains and the arm's q (and v) out of it
            (`FlexibleLinkSensor`'s `plant_state_readout`: one input read per sample), instead of `strains_port`,
            `arm_position_port` and `arm_state_port`, which are then None.

    Raises:
        ValueError: if `flange_frame` is not a frame of the finalised `control_plant`, or the ports' sizes do not
            fit the link and the arm.
    """
    config = EstimatorConfig() if config is None else config
    if not control_plant.is_finalized():
        raise ValueError("AddFlexibleLinkSensing: control_plant must be finalised")
    if flange_frame.GetParentPlant() is not control_plant:
        raise ValueError(
            f"AddFlexibleLinkSensing: flange_frame={flange_frame.scoped_name()!r} is not a frame of control_plant "
            "(pass the control plant's own frame object)"
        )
    # the sensor differentiates v or simulates the IMU from the arm's state
    reads_state = joint_motion is not None or arm_acceleration_port is not None or imu_vdot_step is not None
    nq, nv = control_plant.num_positions(), control_plant.num_velocities()
    from_plant_state = plant_state_readout is not None
    if (plant_state_port is None) == from_plant_state:
        raise ValueError(
            "AddFlexibleLinkSensing: plant_state_port and plant_state_readout go together (got "
            f"plant_state_port {'given' if plant_state_port is not None else 'None'}, plant_state_readout "
            f"{'given' if from_plant_state else 'None'})"
        )
    if from_plant_state:
        if not fused:
            raise ValueError(f"AddFlexibleLinkSensing: plant_state_readout needs fused=True; got fused={fused!r}")
        if strains_port is not None:
            raise ValueError(
                "AddFlexibleLinkSensing: strains_port is given with plant_state_readout; expected None (the sensor "
                "reads the strains from plant_state_port)"
            )
        PlantStateReadout.check(plant_state_readout, "AddFlexibleLinkSensing", 3 * link.num_stations, nq, nv)
    elif strains_port is None:
        raise ValueError("AddFlexibleLinkSensing: strains_port is None; expected the gauges' strains (3·N_e)")
    sizes = []
    if from_plant_state:
        n_x = np.shape(plant_state_readout.strain_readout)[1]
        sizes.append((plant_state_port, n_x, f"the n_x = {n_x} columns of plant_state_readout.strain_readout"))
    else:
        sizes.append((strains_port, 3 * link.num_stations, "3·N_e strains"))
        if reads_state:
            sizes.append((arm_state_port, nq + nv, "control_plant's [q; v]"))
        else:
            sizes.append((arm_position_port, nq, "control_plant's q"))
    if arm_acceleration_port is not None:
        sizes.append((arm_acceleration_port, nv, "control_plant's v̇"))
    if problem := _motion_wiring_problem(
        config,
        fused,
        clamp_motion_port,
        imu_readings_port,
        imu_readout,
        arm_position_port,
        arm_state_port,
        arm_acceleration_port,
        joint_motion,
        imu_vdot_step,
        from_plant_state,
    ):
        raise ValueError(f"AddFlexibleLinkSensing: {problem}")  # fmt: skip
    for port, size, what in sizes:
        if port.size() != size:
            raise ValueError(f"AddFlexibleLinkSensing: {port.get_name()!r} has size {port.size()}; expected {what}")
    if imu_readings_port is not None and imu_readings_port.size() != 6:
        raise ValueError(
            f"AddFlexibleLinkSensing: {imu_readings_port.get_name()!r} has size {imu_readings_port.size()}; expected "
            "the IMU's 6 readings [m; ω]"
        )
    if gauge_bridges is not None and not fused:
        raise ValueError("AddFlexibleLinkSensing: gauge_bridges needs fused=True (the bridges in the sensor's update)")
    if fused and config.dynamics != "static":
        raise ValueError(
            f"AddFlexibleLinkSensing: fused=True with config.dynamics={config.dynamics!r}; the fused sensor is the "
            "static estimator: use fused=False for the modal observer"
        )
    if fused:
        sensor = builder.AddNamedSystem(
            f"{name}_sensor",
            FlexibleLinkSensor(
                link,
                control_plant,
                flange_frame=flange_frame,
                X_FC0=X_FC0,
                config=config,
                saturation_limit=saturation_limit,
                tare_strains=tare_strains,
                shape_arc_lengths=shape_arc_lengths,
                imu=imu_readout,
                imu_from_kinematics=arm_acceleration_port is not None or imu_vdot_step is not None,
                joint_motion=joint_motion,
                gauge_bridges=gauge_bridges,
                imu_vdot_step=imu_vdot_step,
                plant_state_readout=plant_state_readout,
            ),
        )
        if from_plant_state:
            builder.Connect(plant_state_port, sensor.get_plant_state_input_port())
        else:
            builder.Connect(strains_port, sensor.get_strains_input_port())
            if reads_state:
                builder.Connect(arm_state_port, sensor.get_arm_state_input_port())
            else:
                builder.Connect(arm_position_port, sensor.get_arm_position_input_port())
        if clamp_motion_port is not None:
            builder.Connect(clamp_motion_port, sensor.GetInputPort("clamp_motion"))
        if imu_readings_port is not None:
            builder.Connect(imu_readings_port, sensor.GetInputPort("imu_readings"))
        if arm_acceleration_port is not None:
            builder.Connect(arm_acceleration_port, sensor.GetInputPort("arm_acceleration"))
        return FlexibleLinkSensing(
            estimator=sensor, endpoint=sensor, X_FC0=RigidTransform(X_FC0), gravity_hold=None, sensor=sensor
        )
    endpoint = builder.AddNamedSystem(
        f"{name}_endpoint", FlexibleEndpoint(control_plant, flange_frame=flange_frame, X_FC0=X_FC0)
    )
    builder.Connect(arm_position_port, endpoint.get_arm_position_input_port())
    gravity_hold = None
    if config.selfweight == "model":
        gravity_hold = builder.AddNamedSystem(f"{name}_gravity_hold", InitializedZeroOrderHold(config.sample_period, 3))
        builder.Connect(endpoint.GetOutputPort("gravity_C0"), gravity_hold.get_input_port())
    if config.dynamics == "modal":  # the static estimate corrected by the modal observer (docs/math.md 3.9)
        if tare_strains is not None:
            raise ValueError("AddFlexibleLinkSensing: config.dynamics='modal' takes no tare_strains (selfweight model)")
        estimator = builder.AddNamedSystem(
            f"{name}_estimator",
            DynamicLinkEstimator(
                link, config=config, shape_arc_lengths=shape_arc_lengths, saturation_limit=saturation_limit
            ),
        )
        builder.Connect(strains_port, estimator.GetInputPort("strains"))
        builder.Connect(gravity_hold.get_output_port(), estimator.GetInputPort("gravity_C0"))
    else:
        estimator = FlexibleLinkEstimator.AddToBuilder(
            builder=builder,
            link=link,
            strains_port=strains_port,
            gravity_C0_port=None if gravity_hold is None else gravity_hold.get_output_port(),
            config=config,
            shape_arc_lengths=shape_arc_lengths,
            tare_strains=tare_strains,
            saturation_limit=saturation_limit,
            name=f"{name}_estimator",
        )
    if clamp_motion_port is not None:
        builder.Connect(clamp_motion_port, estimator.GetInputPort("clamp_motion"))
    builder.Connect(estimator.GetOutputPort("X_C0Cn"), endpoint.GetInputPort("X_C0Cn"))
    builder.Connect(estimator.GetOutputPort("F_Cno_C0"), endpoint.GetInputPort("F_Cno_C0"))
    return FlexibleLinkSensing(
        estimator=estimator, endpoint=endpoint, X_FC0=RigidTransform(X_FC0), gravity_hold=gravity_hold
    )
