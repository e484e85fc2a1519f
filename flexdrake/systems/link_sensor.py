"""The lean sensing chain: estimate and world composition in one periodic update, every output held in state.

`FlexibleLinkSensor` does what `FlexibleLinkEstimator` followed by `FlexibleEndpoint` do (the same core estimator,
the same equations of the arm's kinematics), but crosses into Python once per gauge sample, and that crossing makes
one compiled call: its periodic update reads the strains, q (and the clamp's motion) and hands them to
`flexdrake.core._packed_kernel.sensor_step`, which computes the flange's pose and Jacobian (the jitted
`core.serial_chain` of the control plant's serial chain; Drake's `CalcPoseInWorld` and `CalcJacobianSpatialVelocity`
for plants that are not a serial chain of revolute and prismatic joints), the estimate (`estimate_one`, the core's
kernel), X_WCn = X_WF(q) · X_FC0 · X_C0Cn, the wrench in the world and J_WCn, and writes them into ONE discrete
state vector (`flexdrake.core._packed_kernel.sensor_state_layout`). Samples the kernel hands back (dropped or
over-range readings, a bend beyond the series' limit, order "exact") go through the numpy estimator
(`LinkEstimator.estimate_packed`) and the same composition.

The outputs. The system is a Diagram: the state vector goes through a C++ `Demultiplexer` to the vector output ports
(`X_WCn_vector`, `F_Cno_W_vector`, `J_WCn_vector`, `valid`, `residual_ratio`, `gravity_C0`, `X_WC0_vector`,
`X_C0Cn_vector`, `F_Cno_Cn_vector`, `F_Cno_C0_vector`), so a controller or a logger reading them costs no Python.
The Drake-typed outputs (`X_WCn` RigidTransform, `F_Cno_W` SpatialForce, `J_WCn` 6 × n_v ndarray, `X_WC0`,
`X_C0Cn`, `F_Cno_Cn`, `F_Cno_C0`), for users and controllers that read Drake types, are output ports of the update's
own leaf built from the state vector when evaluated (cached: once per sample at most; no leaf of their own, since
every system in a diagram costs the simulator some work at every step); `shape_C0` and `F_Cno_C0_std` likewise
(display and error bars). (Measured, docs/simulation.md section 3: one state vector and a Demultiplexer cost 9.7 µs per
update against 17.3 µs for twelve state groups with a state output port each.)

Timing (docs/simulation.md, "Update order at one instant"). The update is an *unrestricted* update at t_k = offset
+ k · sample_period: Drake applies it before the discrete updates of the same instant, which therefore see its
result. It reads the strains and q of the same plant state x_k, the state before the plant's step at t_k, when its
`strains` input is the gauges' reading of that instant (`StrainGaugeArray.strains_now` in simulation; on hardware,
a driver sampling strains and encoders together). So the outputs are the estimate of the instant t_k, link and arm
alike, and a discrete controller updating at t_k (the plant's actuation) already uses them: no sample of delay
between the gauges and the control. Its latency against the plant is that of the sampling: the estimate of t_k
holds until t_(k+1); an observer of the state after the step at t_k (a logger, a publish event, an on-demand
output such as `FlexibleEndpoint`'s, which composes the q after the step) sees x_(k+1), one plant step later. To
compare the estimate with the truth, compare it with the truth of the same instant (the truth sampled at the gauge
instants). Invalid samples keep the last valid X_C0Cn and wrench (composed with the current q) and set `valid` to
0, as the separate systems do. The clamp motion input (`config.inertia` "imu"/"joints") is read as it is at t_k,
i.e. the sources' sample of the previous gauge instant (they are discrete systems): one sample older than the
strains.

The clamp's motion computed in the update (`imu=`, `joint_motion=`): instead of a `clamp_motion` source, the sensor
reads the IMU's readings (`imu_readings`; in simulation the arm's [q; v] and v̇ from which it computes the ideal
readings itself, `imu_from_kinematics`, v̇ from the plant's port or, at a sample period of whole plant steps, from the
difference of two samples' v, `imu_vdot_step`: the plant's v̇ at one step per sample, their mean at more) or the arm's
[q; v] (`arm_state`, the joints) at t_k and turns them into [a_C0, ω, α] in the same compiled call
(`flexdrake.core.imu_readout`, `flexdrake.core.joint_motion`: the separate sources' equations, in simulation the IMU's
noise too), so that the motion costs no system and no crossing of its own (measured in docs/architecture.md). By default
the sample of t_k is compensated with the motion of t_(k−1), exactly as with the separate sources (`aligned` for the
motion of t_k itself). The motion used and whether the contact gate held the sample are outputs (`clamp_motion_used`,
`held_by_contact`).

The gauges' non-idealities in the update (`gauge_bridges=`, the station's simulation): the `strains` input is then
the noise-free read-out of the instant and the same compiled call takes the bridges' reading of it
(`flexdrake.core.gauge_bridges`: gain and misalignment, bias, white noise, quantisation, full scale, stuck, dead and
railed channels, dropouts; the same readings as the simulated gauges' own Python system, which then is not built)
before estimating it; the readings and the true strains of the sample are outputs (`gauge_readings`,
`gauge_strains_true`).
"""

from __future__ import annotations

import dataclasses as dc
import inspect
import math

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable, ModelInstanceIndex
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, InputPort, LeafSystem, State
from pydrake.systems.primitives import Demultiplexer

from flexdrake.core import _packed_kernel, flat_arguments
from flexdrake.core.checks import is_finite_real, plant_steps_per_sample
from flexdrake.core.estimator import LinkEstimator
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.gauge_bridges import GaugeBridges
from flexdrake.core.imu_readout import ImuReadout, lower_half_pwl
from flexdrake.core.joint_motion import JointMotionReadout
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.serial_chain import CHAIN_SLOTS
from flexdrake.systems.link_estimator import shape_arc_lengths_for, shape_poses, wrench_std
from flexdrake.systems.serial_chain import serial_chain_from_plant

_STEP_PARAMETERS = tuple(
    inspect.signature(getattr(_packed_kernel.sensor_step, "py_func", _packed_kernel.sensor_step)).parameters
)
"""`sensor_step`'s parameter names, in order (the sensor's constants are packed by name)."""

__all__ = ["FlexibleLinkSensor", "PlantStateReadout"]

_VECTOR_PORTS = {  # output port name: the state vector's slot (`sensor_state_layout`)
    "X_WCn_vector": "X_WCn",
    "F_Cno_W_vector": "F_Cno_W",
    "J_WCn_vector": "J_WCn",
    "valid": "valid",
    "residual_ratio": "residual_ratio",
    "gravity_C0": "gravity_C0",
    "X_WC0_vector": "X_WC0",
    "X_C0Cn_vector": "X_C0Cn",
    "F_Cno_Cn_vector": "F_Cno_Cn",
    "F_Cno_C0_vector": "F_Cno_C0",
    "clamp_motion_used": "clamp_motion",
    "held_by_contact": "held_by_contact",
    "gauge_readings": "gauge_readings",  # with gauge_bridges
    "gauge_strains_true": "gauge_strains_true",  # with gauge_bridges
}


def _pose(vector: np.ndarray) -> RigidTransform:
    """[p (3), R row-major (9)] -> RigidTransform (R is a rotation to round-off by construction)."""
    return RigidTransform(RotationMatrix.MakeUnchecked(vector[3:12].reshape(3, 3)), vector[:3])


@dc.dataclass(frozen=True, eq=False)
class PlantStateReadout:
    """How a simulated `FlexibleLinkSensor` reads the gauges and the arm from the simulation plant's state
    x = [q; v] (n_x) in one input, instead of the gauges' read-out and the arm's state as two.

    `strain_readout` (3·N_e, n_x): K_ε with the noise-free strains ε = K_ε x (`FlexibleLinkModel.strain_readout`,
    what `StrainGaugeArray`'s C++ read-out computes); `arm_positions` (n_q,) and `arm_velocities` (n_v,): the
    indices in x of the control plant's q and v, in its order (`for_model_instance`)."""

    strain_readout: np.ndarray
    arm_positions: np.ndarray
    arm_velocities: np.ndarray

    @staticmethod
    def for_model_instance(
        plant: MultibodyPlant, arm: ModelInstanceIndex, strain_readout: np.ndarray
    ) -> PlantStateReadout:
        """The readout of the finalised `plant`'s state for the arm model instance `arm` (whose q and v are the
        control plant's, in `plant.GetPositions(context, arm)`'s order) and the gauges' `strain_readout`."""
        nq = plant.num_positions()
        positions = plant.GetPositionsFromArray(arm, np.arange(nq, dtype=float))
        velocities = nq + plant.GetVelocitiesFromArray(arm, np.arange(plant.num_velocities(), dtype=float))
        return PlantStateReadout(
            np.array(strain_readout, dtype=float), positions.astype(np.int64), velocities.astype(np.int64)
        )

    @staticmethod
    def check(readout: object, owner: str, num_channels: int, nq: int, nv: int) -> None:
        """Raises a one-line ValueError, prefixed by `owner`, unless `readout` is a `PlantStateReadout` that fits a
        sensor of `num_channels` strains and an arm of (nq, nv) (`problem`)."""
        if not isinstance(readout, PlantStateReadout):
            raise ValueError(f"{owner}: plant_state_readout={readout!r}; expected a PlantStateReadout")
        if problem := readout.problem(num_channels, nq, nv):
            raise ValueError(f"{owner}: plant_state_readout.{problem}")

    def problem(self, num_channels: int, nq: int, nv: int) -> str | None:
        """The first way this readout does not fit a sensor of `num_channels` strains and an arm of (nq, nv), as
        one line, or None."""
        K = np.asarray(self.strain_readout)
        if K.ndim != 2 or K.shape[0] != num_channels or K.shape[1] < nq + nv or K.dtype.kind not in "iuf":
            return (
                f"strain_readout has shape {K.shape} and dtype {K.dtype}; expected real numbers of shape "
                f"(3·N_e = {num_channels}, n_x ≥ {nq + nv})"
            )
        if not np.all(np.isfinite(K)):
            return f"strain_readout has {np.count_nonzero(~np.isfinite(K))} non-finite entries; expected finite ones"
        for name, index, size in (
            ("arm_positions", self.arm_positions, nq),
            ("arm_velocities", self.arm_velocities, nv),
        ):
            index = np.asarray(index)
            if index.dtype.kind not in "iu" or index.shape != (size,):
                return f"{name} has shape {index.shape} and dtype {index.dtype}; expected {size} integer indices"
            if size and (index.min() < 0 or index.max() >= K.shape[1]):
                return (
                    f"{name} has values in [{index.min()}, {index.max()}]; expected indices in [0, n_x = {K.shape[1]})"
                )
        return None


class _SensorUpdate(LeafSystem):
    """The sensor's one update per gauge sample and its state vector (`FlexibleLinkSensor`)."""

    def __init__(
        self, link, control_plant, flange_frame, X_FC0, config, offset, core, jit_kinematics, sources, shape_s
    ):
        """`sources`: (imu, imu_from_kinematics, joint_motion, gauge_bridges, imu_vdot_step, plant_state_readout),
        as `FlexibleLinkSensor` takes them; `shape_s`: the arc lengths of `shape_C0`."""
        super().__init__()
        imu, imu_from_kinematics, joint_motion, bridges, vdot_step, plant_readout = sources
        self._core = core
        self._config = config
        self._plant = control_plant
        self._plant_context = control_plant.CreateDefaultContext()
        self._flange = flange_frame
        self._world = control_plant.world_frame()
        nv = control_plant.num_velocities()
        self.layout = _packed_kernel.sensor_state_layout(
            nv,
            link.num_stations,
            imu=imu is not None,
            joints=joint_motion is not None,
            gauges=bridges is not None,
            imu_by_difference=vdot_step is not None,
            num_positions=control_plant.num_positions(),
        )
        self._chain = serial_chain_from_plant(control_plant, flange_frame) if jit_kinematics else None
        if (imu_from_kinematics or joint_motion is not None) and self._chain is None:
            raise ValueError(
                "FlexibleLinkSensor: imu_from_kinematics and joint_motion need the path from the world to "
                "flange_frame to be a serial chain of revolute, prismatic and weld joints"
            )
        self._model = config.selfweight == "model"
        nq = control_plant.num_positions()
        self._nq = nq
        # A sensor that computes the clamp's motion itself reads [q; v] in one port (one read per sample).
        self._reads_state = imu_from_kinematics or joint_motion is not None
        self._strains = self._arm_input = self._plant_state = None
        if plant_readout is not None:  # one read: the plant's state, the strains and (q, v) taken from it
            # private copies (the caller's arrays may change; the kernel indexes x with these unchecked)
            K = np.array(plant_readout.strain_readout, dtype=float, order="C")
            self._plant_state = self.DeclareVectorInputPort("plant_state", K.shape[1])
            velocities = plant_readout.arm_velocities if self._reads_state else np.zeros(0)
            self._readout_args = (
                K,
                np.array(plant_readout.arm_positions, dtype=np.int64),
                np.array(velocities, dtype=np.int64),
            )
            # the kernel's outputs, read back by the numpy path and Drake's kinematics
            self._read = (np.zeros(K.shape[0]), np.zeros(nq), np.zeros(nv if self._reads_state else 0))
        else:
            self._strains = self.DeclareVectorInputPort("strains", 3 * link.num_stations)
            if self._reads_state:
                self._arm_input = self.DeclareVectorInputPort("arm_state", nq + nv)
            else:
                self._arm_input = self.DeclareVectorInputPort("arm_position", nq)
        self._imu = self._acceleration = None
        if imu_from_kinematics:  # v̇ from a port, or by the difference of the samples' v (`imu_vdot_step`)
            if vdot_step is None:
                self._acceleration = self.DeclareVectorInputPort("arm_acceleration", nv)
        elif imu is not None:
            self._imu = self.DeclareVectorInputPort("imu_readings", 6)
        self._reads_imu = imu is not None
        self._joints = joint_motion is not None
        moving = config.inertia != "none" and imu is None and joint_motion is None
        self._motion = self.DeclareVectorInputPort("clamp_motion", 9) if moving else None
        L = self.layout
        initial = np.zeros(max(part.stop for part in L.values()))
        if imu is not None:
            initial[L["imu"]] = imu.initial_state()
        if joint_motion is not None:
            initial[L["joints"]] = joint_motion.initial_state(nv)
        if vdot_step is not None:  # [t, q, v] of the current and the previous sample: none yet
            samples = initial[L["imu_arm_samples"]]  # a view
            samples[0] = samples[len(samples) // 2] = np.nan
        identity = np.concatenate([np.zeros(3), np.eye(3).ravel()])
        initial[L["X_WCn"]] = identity
        initial[L["X_WC0"]] = identity
        initial[L["X_C0Cn"]] = np.concatenate([[link.length, 0.0, 0.0], np.eye(3).ravel()])
        self._state = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.sample_period, float(offset), self._update)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._update)
        self.DeclareStateOutputPort("state", self._state)
        # The Drake-typed outputs from the same state, on demand (no leaf of their own: a leaf costs every step).
        _declare_drake_typed_outputs(
            self,
            lambda context: context.get_discrete_state(self._state).get_value(),
            {self.discrete_state_ticket(self._state)},
            self.layout,
            nv,
            core,
            shape_s,
        )
        chain = self._chain
        self._X_WF = np.zeros((3, 4))  # the flange's pose and Jacobian, when Drake computes them
        self._J_F = np.zeros((6, nv))
        if core.selfweight == "tare" and core._tare is None:
            raise ValueError("FlexibleLinkSensor: selfweight='tare' needs tare_strains")
        tare = core._no_tare if core._tare is None else np.ascontiguousarray(core._tare.reshape(-1))
        self._estimates = core._kernel_constants is not None  # the series orders; "exact" is the numpy path's
        self._step = _packed_kernel.ESTIMATE if self._estimates else _packed_kernel.GRAVITY_ONLY
        constants = core._kernel_constants
        if constants is None:  # placeholders of the right types (never evaluated: `estimate` is False)
            constants = LinkEstimator.from_config(link, dc.replace(config, order="second"))._kernel_constants
        self._moves = self._motion is not None or self._reads_imu or self._joints
        quadrature = core._kernel_motion_constants() if self._moves else core._no_motion_constants
        self._bridges = bridges
        self._no_noise = np.zeros(0)
        self._no_readings = np.zeros(6)
        self._no_velocity = np.zeros(0)
        gate = core.inertia_contact_force
        self._contact_force = math.inf if gate is None or not self._moves else gate
        self._no_packed = np.zeros(24)
        # `sensor_step`'s constant arguments by name, packed once (`SENSOR_CONSTANTS`): a call unboxes 19 arguments.
        named = {
            "use_chain": chain is not None,
            "X_FC0": np.ascontiguousarray(RigidTransform(X_FC0).GetAsMatrix34()),
            "gravity_W": np.array(control_plant.gravity_field().gravity_vector(), dtype=float),
            "imu_on": self._reads_imu,
            "joints_on": self._joints,
            "joint_params": np.zeros(0) if joint_motion is None else joint_motion.kernel_params(),
            "contact_force": self._contact_force,
            "bridge_params": np.zeros(0) if bridges is None else np.array(bridges.kernel_params),
        }
        if chain is None:  # Drake's kinematics: the kernel never reads the chain's slots
            named.update(flat_arguments.empty(CHAIN_SLOTS))
        else:
            named.update(flat_arguments.named(CHAIN_SLOTS, chain.arrays))
        # v̇ by difference processes the previous sample and uses its own motion: the readout's, not aligned.
        params = None if imu is None else (imu if vdot_step is None else dc.replace(imu, aligned=True)).kernel_params()
        imu_args = (np.zeros(0), np.zeros(0), np.zeros(0)) if imu is None else (params, *lower_half_pwl())
        named.update(zip(("imu_params", "imu_knots", "imu_slopes"), imu_args, strict=True))
        # estimate_one's constants, in its order
        tail = _STEP_PARAMETERS[_STEP_PARAMETERS.index("tare") : _STEP_PARAMETERS.index("imu_vdot_period")]
        named.update(zip(tail, (tare, *constants, *quadrature), strict=True))
        # The kernel's v̇ = (v_k − v_(k−1)) / T over the sample period T (m whole plant steps: their mean v̇).
        named["imu_vdot_period"] = 0.0 if vdot_step is None else float(config.sample_period)
        self._constants = flat_arguments.pack(_packed_kernel.SENSOR_CONSTANTS, named).arguments()

    @property
    def uses_jit_kinematics(self) -> bool:
        return self._chain is not None

    def _update(self, context: Context, state: State) -> None:
        x = None
        if self._plant_state is None:
            arm = self._arm_input.Eval(context)
            if self._reads_state:
                q, v = arm[: self._nq], arm[self._nq :]
            else:
                q, v = arm, self._no_velocity
        else:  # the kernel reads the strains and (q, v) out of x into these buffers
            x = self._plant_state.Eval(context)
            strains, q, v = self._read
            if self._chain is None:  # Drake's kinematics need q first
                _packed_kernel.read_plant_state(x, *self._readout_args, strains, q, v)
        if self._chain is None:  # Drake's kinematics (not a serial chain of revolute and prismatic joints)
            self._plant.SetPositions(self._plant_context, q)
            self._X_WF[:] = self._flange.CalcPoseInWorld(self._plant_context).GetAsMatrix34()
            self._J_F[:] = self._plant.CalcJacobianSpatialVelocity(
                self._plant_context, JacobianWrtVariable.kV, self._flange, np.zeros(3), self._world, self._world
            )
        out = state.get_mutable_discrete_state().get_mutable_value()  # the leaf's one group: `self._state`
        motion = self._core._no_motion if self._motion is None else self._motion.Eval(context)
        readings = self._no_readings if self._imu is None else self._imu.Eval(context)
        vdot = self._no_velocity if self._acceleration is None else self._acceleration.Eval(context)
        t = context.get_time()
        noise = self._no_noise if self._bridges is None else self._bridges.noise_at(t)
        # The per-sample call written out (not through `_call`: one Python frame and argument tuple fewer).
        if x is None:
            strains = self._strains.Eval(context)
            status, _ = _packed_kernel.sensor_step_flat(
                q, strains, motion, self._X_WF, self._J_F, readings, v, vdot, t, noise, self._step, self._no_packed,
                False, 0.0, *self._constants, out,
            )  # fmt: skip
        else:
            status, _ = _packed_kernel.sensor_step_from_plant_state(
                x, *self._readout_args, strains, q, v, motion, self._X_WF, self._J_F, readings, vdot, t, noise,
                self._step, self._no_packed, False, 0.0, *self._constants, out,
            )  # fmt: skip
        if status == _packed_kernel.GENERAL:  # the numpy path, then the same composition
            if x is not None:  # the kernel's buffers are rewritten at the next sample
                strains, q, v = strains.copy(), q.copy(), v.copy()
            args = (q, strains, motion, readings, v, vdot, t, noise)
            L = self.layout
            used = out[L["clamp_motion"]].copy() if self._moves else None
            packed, ratio, held = self._core.estimate_packed_with_gate(
                strains if self._bridges is None else out[L["gauge_readings"]].copy(),
                gravity_C0=out[L["gravity_C0"]].copy() if self._model else None,
                clamp_motion=used,
                contact_force=None if math.isinf(self._contact_force) else self._contact_force,
            )
            valid = packed is not None
            given = packed if valid else self._no_packed
            self._call(*args, _packed_kernel.GIVEN, given, valid, ratio, out)  # the bridges' reading again, alike
            out[L["held_by_contact"]] = 1.0 if held else 0.0

    def _call(
        self, q, strains, motion, readings, v, vdot, time, noise, step, given, valid, ratio, out
    ) -> tuple[int, float]:
        """`sensor_step` with this sensor's constants (packed once: `sensor_step_flat`)."""
        return _packed_kernel.sensor_step_flat(
            q, strains, motion, self._X_WF, self._J_F, readings, v, vdot, time, noise, step, given, valid, ratio,
            *self._constants, out,
        )  # fmt: skip


def _declare_drake_typed_outputs(
    system: LeafSystem, read_state, on: set, layout: dict[str, slice], nv: int, core: LinkEstimator, shape_s: np.ndarray
) -> None:
    """Declares on `system` the Drake-typed outputs of `FlexibleLinkSensor`, built from its state vector (`read_state
    (context)`, which depends on the tickets `on`) when evaluated."""
    held = slice(layout["X_C0Cn"].start, layout["strains"].stop)
    L = layout

    def declare(name, model, convert):
        def calc(context: Context, out: AbstractValue) -> None:
            out.set_value(convert(read_state(context)))

        system.DeclareAbstractOutputPort(name, model, calc, prerequisites_of_calc=on)

    declare("X_WCn", lambda: Value(RigidTransform()), lambda x: _pose(x[L["X_WCn"]]))
    declare("F_Cno_W", lambda: Value(SpatialForce.Zero()), lambda x: SpatialForce(x[L["F_Cno_W"]]))
    declare(
        "J_WCn",
        lambda: AbstractValue.Make(np.zeros((6, nv))),
        lambda x: np.ascontiguousarray(x[L["J_WCn"]].reshape(nv, 6).T),
    )
    declare("X_WC0", lambda: Value(RigidTransform()), lambda x: _pose(x[L["X_WC0"]]))
    declare("X_C0Cn", lambda: Value(RigidTransform()), lambda x: _pose(x[L["X_C0Cn"]]))
    declare("F_Cno_Cn", lambda: Value(SpatialForce.Zero()), lambda x: SpatialForce(x[L["F_Cno_Cn"]]))
    declare("F_Cno_C0", lambda: Value(SpatialForce.Zero()), lambda x: SpatialForce(x[L["F_Cno_C0"]]))
    declare(
        "shape_C0",
        lambda: AbstractValue.Make([RigidTransform()] * shape_s.size),
        lambda x: shape_poses(core, x[held], shape_s),
    )
    system.DeclareVectorOutputPort(
        "F_Cno_C0_std",
        6,
        lambda context, out: out.SetFromVector(wrench_std(core, read_state(context)[held])),
        prerequisites_of_calc=on,
    )


class FlexibleLinkSensor(Diagram):
    """Endpoint pose, wrench and Jacobian in the world from the gauge strains and the arm's q, in one update.

    .. pydrake_system::

        name: FlexibleLinkSensor
        input_ports:
        - strains (without plant_state_readout)
        - arm_position (or arm_state with imu_from_kinematics or joint_motion; without plant_state_readout)
        - plant_state (with plant_state_readout, instead of strains and arm_position or arm_state)
        - clamp_motion (config.inertia "imu" or "joints", without imu or joint_motion)
        - imu_readings (with imu)
        - arm_acceleration (with imu_from_kinematics, without imu_vdot_step)
        output_ports:
        - X_WCn
        - F_Cno_W
        - J_WCn
        - valid
        - residual_ratio
        - gravity_C0
        - X_WCn_vector
        - F_Cno_W_vector
        - J_WCn_vector
        - X_WC0_vector
        - X_C0Cn_vector
        - F_Cno_Cn_vector
        - F_Cno_C0_vector
        - clamp_motion_used
        - held_by_contact
        - gauge_readings (with gauge_bridges)
        - gauge_strains_true (with gauge_bridges)
        - state
        - X_WC0
        - X_C0Cn
        - F_Cno_Cn
        - F_Cno_C0
        - shape_C0
        - F_Cno_C0_std

    Ports (wrenches: applied by the environment on the link at the endpoint origin Cno, moment about Cno, Drake's
    [torque; force] order):
    - `strains`: [ε_α, ε_y, ε_z] per station, size 3·N_e, the reading of the update's instant (module docstring);
      `arm_position`: q of `control_plant`; `clamp_motion`: [a_C0, ω, α] in {C0} (size 9), as on
      `FlexibleLinkEstimator`.
    - `X_WCn`, `F_Cno_W`, `J_WCn`, `X_WC0`, `X_C0Cn`, `F_Cno_Cn`, `F_Cno_C0`, `shape_C0`, `F_Cno_C0_std`,
      `residual_ratio`, `valid`, `gravity_C0`: as on `FlexibleLinkEstimator` and `FlexibleEndpoint` (J_WCn rows
      [ω; v], shape (6, n_v), for the point Cn fixed to the flange at the current deflection). The Drake-typed
      ones are computed from the state when evaluated (module docstring).
    - The vector forms, served by C++ from the state vector: poses `X_WCn_vector`, `X_WC0_vector`, `X_C0Cn_vector`
      as [p (3, m); R row-major (9)]; wrenches `F_Cno_W_vector`, `F_Cno_Cn_vector`, `F_Cno_C0_vector` as
      [torque; force] (6); `J_WCn_vector` the 6 × n_v Jacobian column-major (6·n_v: column c, the velocity v_c,
      at [6c, 6c + 6), rows [ω; v]); `clamp_motion_used` the [a_C0, ω, α] in {C0} (9) the last sample was
      compensated with (zeros with inertia "none"), `held_by_contact` 1 if the contact gate estimated it with
      gravity alone; `state` the whole state vector (`sensor_state_layout`, `state_layout`).
    - `imu_readings` (with `imu`): the IMU's [m; ω] (6) at the update's instant, turned into the motion in the
      update; the estimate uses the previous sample's motion, as with a `clamp_motion` source sampled at the
      same instants, unless the readout is `aligned`.
    - With `plant_state_readout` (in simulation), `plant_state` is the simulation plant's state x (n_x), from which
      the update takes the gauges' noise-free strains K_ε x and the arm's q (and v) itself: one input read per
      sample instead of two, and no read-out or state-splitting system in the diagram (`PlantStateReadout`; the
      station's wiring, `AddSimulatedFlexibleLinkSensing`).
    - With `gauge_bridges`, `strains` are the noise-free strains of the instant (e.g. `StrainGaugeArray(
      sampled_by_consumer=True).strains_true_now`) and the update takes the gauges' reading of them itself:
      `gauge_readings` (3·N_e) the reading of the last sample, as the hardware would deliver it (faults and NaN
      included: what `StrainGaugeArray.strains` holds), `gauge_strains_true` the noise-free strains of that sample
      (`StrainGaugeArray.strains_true`).
    """

    def __init__(
        self,
        link: FlexibleLinkParams,
        control_plant: MultibodyPlant,
        *,
        flange_frame: Frame,
        X_FC0: RigidTransform,
        config: EstimatorConfig | None = None,
        offset: float = 0.0,
        saturation_limit: float | None = None,
        tare_strains: np.ndarray | None = None,
        shape_arc_lengths: np.ndarray | None = None,
        jit_kinematics: bool = True,
        imu: ImuReadout | None = None,
        imu_from_kinematics: bool = False,
        joint_motion: JointMotionReadout | None = None,
        gauge_bridges: GaugeBridges | None = None,
        imu_vdot_step: float | None = None,
        plant_state_readout: PlantStateReadout | None = None,
    ) -> None:
        """Args:
        link: the link and its gauge stations.
        control_plant: the arm alone, finalised.
        flange_frame: the frame F of `control_plant` that {C0} is fixed to; X_FC0: {C0}'s pose in F.
        config: the estimator's settings (`EstimatorConfig()` if None); its `sample_period` is the update's.
        offset: time of the first update (s; then every sample period): 0, the gauges' instants, for a
            `strains` input that reads the gauges at the update's instant (module docstring).
        saturation_limit, tare_strains, shape_arc_lengths: see `FlexibleLinkEstimator`.
        jit_kinematics: the arm's kinematics compiled (`core.serial_chain`) when the path from the world to the
            flange is a serial chain of revolute, prismatic and weld joints; False, or any other plant: Drake's
            (`CalcPoseInWorld`, `CalcJacobianSpatialVelocity`, from Python: ~2 crossings more per sample).
        imu: with config.inertia "imu", read the IMU itself: an `imu_readings` input [m (3, m/s²); ω (3, rad/s)]
            in {C0} (the specific force and the angular velocity, e.g. Drake's `Accelerometer` and `Gyroscope` at
            C0) instead of `clamp_motion`, turned into the clamp's motion in the same update as the estimate
            (`flexdrake.core.imu_readout`: in simulation also the IMU's noise and bias). None: the motion comes
            from the `clamp_motion` input.
        imu_from_kinematics: with `imu`, in simulation: the IMU's ideal readings computed in the update from the
            arm's `arm_state` [q; v] (an input instead of `arm_position`) and `arm_acceleration` v̇ (e.g. the
            plant's arm state and generalized acceleration output ports), on the compiled chain
            (`core.serial_chain.point_motion`): what Drake's `Accelerometer` and `Gyroscope` at C0 on a body
            welded to the flange read, without their systems (`imu_readings` is then absent); with `imu_vdot_step`
            at more than one plant step per sample, the accelerometer's sample is the mean over the sample period
            instead (below). Needs the compiled kinematics (a serial chain, `jit_kinematics`).
        joint_motion: with config.inertia "joints", the clamp's motion from the arm's joints in the same update:
            an `arm_state` input [q; v] instead of `arm_position` and `clamp_motion`, v̇ its filtered difference
            (`flexdrake.core.joint_motion`: `ClampMotionFromJoints`' equations). Needs the compiled kinematics.
        gauge_bridges: in simulation, the gauges' non-idealities applied in the update (`flexdrake.core.
            gauge_bridges`, e.g. `StrainGaugeArray.bridges()`): `strains` are then the true strains, sampled at
            the gauge instants k · sample_period (`offset` 0), and the readings are outputs (class docstring), the
            same readings as the gauges' own system takes, without its update and output per sample.
        imu_vdot_step: with `imu_from_kinematics`, a readout that is not `aligned` and a sample period T that is a
            whole number m of the plant's discrete step h (s), that step: v̇ is then taken as the difference of two
            samples' v, (v_k − v_(k−1)) / T, the mean of the discrete plant's v̇ over the m steps from t_(k−1) (at
            m = 1 its v̇ of sample k − 1 exactly, (v_next − v) / h), and the ideal readings of sample k − 1 are
            processed at t_k, when the readout uses them (the motion of the previous sample), at that sample's
            (q, v). At m = 1 the same motion as from an `arm_acceleration` input; at m > 1 a mean accelerometer's
            (`flexdrake.sim.imu.ImuNoiseConfig.accelerometer_sampling` "mean"; the port gives the step that starts
            at t_(k−1) instead). Either way without the plant's acceleration kinematics (every body's, ~5 µs per
            sample at N = 20: docs/simulation.md section 6); the `arm_acceleration` input is then absent. A sample
            with no sample one period before it has no motion (zeros, as the first sample): after an
            initialisation off the sample grid, the first sample on it. A state changed by the user between two
            samples is taken as the plant's motion (that sample's v̇ is the change over T). None: v̇ from
            `arm_acceleration`.
        plant_state_readout: in simulation, a `plant_state` input (the simulation plant's state x) instead of
            `strains` and `arm_position` / `arm_state`: the strains are the readout's K_ε x (the noise-free
            read-out, as `StrainGaugeArray(sampled_by_consumer=True).strains_true_now` computes it, so usually with
            `gauge_bridges`) and q (and v) the readout's entries of x, taken in the update's compiled call.
        """
        super().__init__()
        config = EstimatorConfig() if config is None else config
        config.validate("FlexibleLinkSensor: config")
        if not control_plant.is_finalized():
            raise ValueError("FlexibleLinkSensor: control_plant must be finalised")
        if not isinstance(flange_frame, Frame) or flange_frame.GetParentPlant() is not control_plant:
            raise ValueError(f"FlexibleLinkSensor: flange_frame={flange_frame!r} must be a frame of control_plant")
        if not (isinstance(offset, (int, float)) and math.isfinite(offset) and 0 <= offset < config.sample_period):
            raise ValueError(
                f"FlexibleLinkSensor: offset={offset!r}; expected a time in [0, sample_period="
                f"{config.sample_period!r}) s"
            )
        if imu is not None:
            if config.inertia != "imu":
                raise ValueError(
                    f"FlexibleLinkSensor: imu given with config.inertia={config.inertia!r}; expected 'imu'"
                )
            if not isinstance(imu, ImuReadout) or imu.sample_period != config.sample_period:
                raise ValueError(
                    f"FlexibleLinkSensor: imu={imu!r}; expected an ImuReadout with sample_period="
                    f"config.sample_period={config.sample_period!r}"
                )
        if joint_motion is not None and (
            config.inertia != "joints"
            or not isinstance(joint_motion, JointMotionReadout)
            or joint_motion.sample_period != config.sample_period
            or not jit_kinematics
        ):
            raise ValueError(
                f"FlexibleLinkSensor: joint_motion={joint_motion!r}; expected a JointMotionReadout with sample_period="
                f"config.sample_period={config.sample_period!r}, config.inertia='joints' (got {config.inertia!r}) and "
                "jit_kinematics=True"
            )
        if imu_from_kinematics and (imu is None or not jit_kinematics):
            raise ValueError(
                f"FlexibleLinkSensor: imu_from_kinematics=True needs an imu readout and jit_kinematics=True (got "
                f"imu={imu!r}, jit_kinematics={jit_kinematics!r})"
            )
        if imu_vdot_step is not None and not (
            imu_from_kinematics
            and not imu.aligned
            and is_finite_real(imu_vdot_step)
            and imu_vdot_step > 0
            and plant_steps_per_sample(config.sample_period, imu_vdot_step) is not None
        ):
            raise ValueError(
                f"FlexibleLinkSensor: imu_vdot_step={imu_vdot_step!r}; expected the plant's discrete step, of which "
                f"config.sample_period={config.sample_period!r} s is a whole number, with imu_from_kinematics=True "
                f"(got {imu_from_kinematics!r}) and an imu readout that is not aligned"
            )
        if gauge_bridges is not None and (
            not isinstance(gauge_bridges, GaugeBridges)
            or gauge_bridges.num_channels != 3 * link.num_stations
            or gauge_bridges.sample_period != config.sample_period
            or offset != 0
        ):
            raise ValueError(
                f"FlexibleLinkSensor: gauge_bridges={gauge_bridges!r}; expected GaugeBridges of 3·N_e = "
                f"{3 * link.num_stations} channels with sample_period=config.sample_period={config.sample_period!r} "
                f"and offset=0 (got {offset!r}): the gauges sample at k · sample_period"
            )
        if plant_state_readout is not None:
            PlantStateReadout.check(
                plant_state_readout, "FlexibleLinkSensor", 3 * link.num_stations, control_plant.num_positions(),
                control_plant.num_velocities(),
            )  # fmt: skip
        link.validate()
        self._link = link
        self._config = config
        self._core = LinkEstimator.from_config(
            link, config, tare_strains=tare_strains, saturation_limit=saturation_limit
        )
        self._shape_s = shape_arc_lengths_for(link, shape_arc_lengths, owner="FlexibleLinkSensor")
        self._core.shape(np.zeros((link.num_stations, 3)), self._shape_s)  # builds (and checks) the evaluator
        builder = DiagramBuilder()
        update = builder.AddNamedSystem(
            "update",
            _SensorUpdate(
                link,
                control_plant,
                flange_frame,
                X_FC0,
                config,
                offset,
                self._core,
                jit_kinematics,
                (imu, imu_from_kinematics, joint_motion, gauge_bridges, imu_vdot_step, plant_state_readout),
                self._shape_s,
            ),
        )
        self._update = update
        layout = update.layout
        names = [name for name, _ in _packed_kernel.SENSOR_SLOTS if layout[name].stop > layout[name].start]
        split = builder.AddNamedSystem(
            "split", Demultiplexer([layout[name].stop - layout[name].start for name in names])
        )
        builder.Connect(update.GetOutputPort("state"), split.get_input_port())
        if plant_state_readout is not None:
            builder.ExportInput(update.GetInputPort("plant_state"), "plant_state")
        else:
            builder.ExportInput(update.GetInputPort("strains"), "strains")
            arm_port = "arm_state" if imu_from_kinematics or joint_motion is not None else "arm_position"
            builder.ExportInput(update.GetInputPort(arm_port), arm_port)
        if imu_from_kinematics:
            if imu_vdot_step is None:
                builder.ExportInput(update.GetInputPort("arm_acceleration"), "arm_acceleration")
        elif imu is not None:
            builder.ExportInput(update.GetInputPort("imu_readings"), "imu_readings")
        elif config.inertia != "none" and joint_motion is None:
            builder.ExportInput(update.GetInputPort("clamp_motion"), "clamp_motion")
        for name in ("X_WCn", "F_Cno_W", "J_WCn"):
            builder.ExportOutput(update.GetOutputPort(name), name)
        for port, slot in _VECTOR_PORTS.items():
            if slot in names:  # the gauges' readings only with gauge_bridges
                builder.ExportOutput(split.get_output_port(names.index(slot)), port)
        builder.ExportOutput(update.GetOutputPort("state"), "state")
        for name in ("X_WC0", "X_C0Cn", "F_Cno_Cn", "F_Cno_C0", "shape_C0", "F_Cno_C0_std"):
            builder.ExportOutput(update.GetOutputPort(name), name)
        builder.BuildInto(self)

    # ------------------------------------------------------------------ properties
    @property
    def link(self) -> FlexibleLinkParams:
        return self._link

    @property
    def config(self) -> EstimatorConfig:
        """The estimator's settings (a copy)."""
        return dc.replace(self._config)

    @property
    def shape_arc_lengths(self) -> np.ndarray:
        """Arc lengths of the `shape_C0` poses (m), shape (S,)."""
        return self._shape_s.copy()

    @property
    def state_layout(self) -> dict[str, slice]:
        """{name: slice} of the `state` output (`flexdrake.core._packed_kernel.sensor_state_layout`)."""
        return dict(self._update.layout)

    @property
    def uses_jit_kinematics(self) -> bool:
        """True if the arm's kinematics are the compiled serial chain's, False if Drake's."""
        return self._update.uses_jit_kinematics

    def get_strains_input_port(self) -> InputPort:
        return self.GetInputPort("strains")

    def get_arm_position_input_port(self) -> InputPort:
        """q of the control plant; a sensor that computes the clamp's motion itself has `arm_state` instead."""
        return self.GetInputPort("arm_position")

    def get_arm_state_input_port(self) -> InputPort:
        """[q; v] of the control plant, for a sensor with `imu_from_kinematics` or `joint_motion`."""
        return self.GetInputPort("arm_state")

    def get_plant_state_input_port(self) -> InputPort:
        """The simulation plant's state, for a sensor with `plant_state_readout` (instead of `strains` and the
        arm's ports)."""
        return self.GetInputPort("plant_state")
