"""What a user without flexdrake would do: the baselines that the strain-gauge estimate is compared with.

- `RigidLinkBaseline`: the endpoint from the arm's joint kinematics with the link assumed straight and rigid,
  X_C0Cn = translation(L e_x). Same `X_WC0`, `X_WCn`, `J_WCn` outputs as `FlexibleEndpoint`; its error is the
  link's whole deflection.
- `WristForceTorqueBaseline`: a six-axis force/torque sensor between the flange and the link's base {C0} (the
  plant's reaction force at the link's base weld), transferred to the endpoint through the straight link's
  geometry. Same sign convention as the estimator: the wrench applied by the environment on the link at the
  endpoint, moment about the endpoint. A real wrist sensor also sees the link's own weight and inertial loads;
  so does this baseline (honestly). With `subtract_link_weight=True` it removes the *static* weight of the
  straight link (the usual tare of an F/T sensor for a known tool, recomputed for the current orientation); the
  link's inertial loads on a moving arm and the weight's shift as the link bends remain as errors.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import Context, DiagramBuilder, InputPort, LeafSystem, OutputPort, ValueProducer

from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.spatial import skew
from flexdrake.systems.endpoint import _ArmEndpointKinematics

__all__ = ["RigidLinkBaseline", "WristForceTorqueBaseline"]


class RigidLinkBaseline(_ArmEndpointKinematics):
    """Endpoint pose and Jacobian from the arm's joint kinematics with the link assumed straight.

    .. pydrake_system::

        name: RigidLinkBaseline
        input_ports:
        - arm_position
        output_ports:
        - X_WC0
        - X_WCn
        - J_WCn
        - gravity_C0

    The ports mean what they mean on `FlexibleEndpoint`, with X_C0Cn = translation(L e_x) fixed.
    """

    def __init__(
        self,
        control_plant: MultibodyPlant,
        *,
        flange_frame: Frame,
        X_FC0: RigidTransform,
        link: FlexibleLinkParams,
    ) -> None:
        """Args:
        control_plant: finalised plant of the arm alone; any arm model.
        flange_frame: the frame F of `control_plant` the link is clamped to.
        X_FC0: pose of the link's base frame {C0} in F.
        link: the link; only its length L (m) is used.
        """
        super().__init__(control_plant, flange_frame=flange_frame, X_FC0=X_FC0)
        self._X_C0Cn_rigid = RigidTransform([link.length, 0.0, 0.0])
        self._declare_endpoint_outputs({self.nothing_ticket()})

    def _X_C0Cn(self, context: Context) -> RigidTransform:
        return self._X_C0Cn_rigid


class WristForceTorqueBaseline(LeafSystem):
    """Endpoint wrench from a wrist force/torque sensor at the link's base, moved to the endpoint rigidly.

    .. pydrake_system::

        name: WristForceTorqueBaseline
        input_ports:
        - reaction_forces
        - X_WC0
        output_ports:
        - F_Cno_C0
        - F_Cno_W

    Ports:
    - `reaction_forces`: the plant's `reaction_forces` output (list of SpatialForce, one per joint). Drake's
      entry for a joint is F_CJc_Jc, the force on the joint's child body at the child frame's origin Jc,
      expressed in Jc; for the link's base weld (child frame {C0}) it is the wrench the flange applies on the
      link at C0, in {C0}.
    - `X_WC0`: the base's pose in the world (AbstractValue RigidTransform), e.g. `RigidLinkBaseline`'s.
    - `F_Cno_C0`, `F_Cno_W`: the estimated wrench applied by the environment on the link at the endpoint of the
      straight link (L e_x in {C0}), moment about that point, in {C0} and in the world (AbstractValue
      SpatialForce, [torque; force], N·m and N). For the straight link {Cn} is parallel to {C0}, so F_Cno_C0 is
      also this baseline's F_Cno_Cn.

    Statics of the link: F_flange (at C0) + F_weight (at C0) + F_env (moved to C0) = 0, so
    F_env at C0 = −F_flange [− F_weight]; then τ_Cn = τ_C0 − (L e_x) × f.
    """

    def __init__(
        self,
        link: FlexibleLinkParams,
        *,
        joint_index: int,
        subtract_link_weight: bool = False,
        gravity_W: np.ndarray | None = None,
    ) -> None:
        """Args:
        link: the link (length L, m; mass ρ A L, kg).
        joint_index: index of the weld joint whose child frame is {C0} in the `reaction_forces` list (e.g.
            `FlexibleLinkModel.base_weld.index()`).
        subtract_link_weight: remove the static weight of the straight link (see the module docstring).
        gravity_W: gravity in the world (m/s²), shape (3,); [0, 0, −9.81] if None. Used only to subtract the
            link's weight.
        """
        super().__init__()
        index = int(joint_index)
        if index < 0:
            raise ValueError(f"WristForceTorqueBaseline: joint_index={joint_index!r} must be a joint index >= 0")
        g = np.array([0.0, 0.0, -9.81] if gravity_W is None else gravity_W, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ValueError(f"WristForceTorqueBaseline: gravity_W={gravity_W!r} must be a finite 3-vector (m/s²)")
        link.validate()
        self._index = index
        self._subtract_weight = bool(subtract_link_weight)
        self._weight_W = link.mass * g  # N
        self._p_C0Cn = np.array([link.length, 0.0, 0.0])
        self._p_C0Ccm = self._p_C0Cn / 2.0  # the straight link's centre of mass
        # The statics below are linear: F_env at Cn = −A F_flange − B (R_WC0ᵀ w_W), with A the shift of a wrench from
        # C0 to Cn ([τ; f] → [τ − p_C0Cn × f; f]) and B = A [[p_C0Ccm]×; I] (the weight at the centre of mass, moved
        # to C0, then to Cn): one product each, computed once here.
        shift = np.eye(6)
        shift[:3, 3:] = -skew(self._p_C0Cn)
        self._shift = shift
        self._weight_to_Cn = shift @ np.vstack([skew(self._p_C0Ccm), np.eye(3)])

        self._reactions = self.DeclareAbstractInputPort("reaction_forces", AbstractValue.Make([SpatialForce.Zero()]))
        self._X_WC0 = self.DeclareAbstractInputPort("X_WC0", Value(RigidTransform()))
        tickets = {self._reactions.ticket()}
        if self._subtract_weight:
            tickets.add(self._X_WC0.ticket())
        self._F_C0 = self.DeclareCacheEntry(
            "F_Cno_C0",
            ValueProducer(allocate=lambda: Value(SpatialForce.Zero()), calc=self._calc_F_Cno_C0),
            prerequisites_of_calc=tickets,
        )
        self.DeclareAbstractOutputPort(
            "F_Cno_C0",
            lambda: Value(SpatialForce.Zero()),
            lambda context, out: out.set_value(self._F_C0.Eval(context)),
            prerequisites_of_calc={self._F_C0.ticket()},
        )
        self.DeclareAbstractOutputPort(
            "F_Cno_W",
            lambda: Value(SpatialForce.Zero()),
            lambda context, out: out.set_value(self._F_C0.Eval(context).Rotate(self._X_WC0.Eval(context).rotation())),
            prerequisites_of_calc={self._F_C0.ticket(), self._X_WC0.ticket()},
        )

    @staticmethod
    def AddToBuilder(
        *,
        builder: DiagramBuilder,
        plant: MultibodyPlant,
        link: FlexibleLinkParams,
        link_base_frame: Frame,
        X_WC0_port: OutputPort,
        subtract_link_weight: bool = False,
        name: str = "wrist_ft",
    ) -> WristForceTorqueBaseline:
        """Adds the baseline for the link whose base frame {C0} is `link_base_frame` of the finalised `plant` and
        connects its inputs: the plant's `reaction_forces` and `X_WC0_port` ({C0}'s pose in the world, e.g.
        `RigidLinkBaseline`'s `X_WC0`). Gravity is the plant's.

        Raises:
            ValueError: if no joint of `plant` has `link_base_frame` as its child frame (the sensor sits in that
                joint: typically the weld of the link to the flange).
        """
        joints = [plant.get_joint(j) for j in plant.GetJointIndices()]
        welds = [j for j in joints if j.frame_on_child().index() == link_base_frame.index()]
        if not welds:
            raise ValueError(
                f"WristForceTorqueBaseline: no joint of the plant has link_base_frame="
                f"{link_base_frame.scoped_name()!r} as its child frame; weld the link's base frame to the flange"
            )
        baseline = builder.AddNamedSystem(
            name,
            WristForceTorqueBaseline(
                link,
                joint_index=int(welds[0].index()),
                subtract_link_weight=subtract_link_weight,
                gravity_W=plant.gravity_field().gravity_vector(),
            ),
        )
        builder.Connect(plant.get_reaction_forces_output_port(), baseline.get_reaction_forces_input_port())
        builder.Connect(X_WC0_port, baseline.GetInputPort("X_WC0"))
        return baseline

    def get_reaction_forces_input_port(self) -> InputPort:
        """The `reaction_forces` input port."""
        return self._reactions

    def _calc_F_Cno_C0(self, context: Context, value: AbstractValue) -> None:
        reactions = self._reactions.Eval(context)
        if self._index >= len(reactions):
            raise RuntimeError(
                f"WristForceTorqueBaseline: joint_index={self._index!r} is out of range for the "
                f"{len(reactions)} entries of reaction_forces"
            )
        F_flange = reactions[self._index].get_coeffs()  # on the link, at C0, in {C0}
        # F_env at C0 = −F_flange [− the weight's wrench at C0]; then τ_Cn = τ_C0 + p_CnC0 × f.
        F = -(self._shift @ F_flange)
        if self._subtract_weight:
            F -= self._weight_to_Cn @ (self._X_WC0.Eval(context).rotation().matrix().T @ self._weight_W)
        value.set_value(SpatialForce(F))
