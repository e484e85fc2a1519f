"""flexdrake's own robot and scene models (the `models/` folder) and the functions that add them to a plant.

`models/package.xml` names the folder `flexdrake` (shipped inside the wheel too), so model files and code can say `package://flexdrake/...`:

- `package://flexdrake/ur5e/ur5e.urdf`: a UR5e arm (UR's published DH kinematics, masses and centres of mass;
  primitive shapes). Its `flange` frame is DH frame 6 of `UR5E_DH` (tests hold the URDF to that table).
- `package://flexdrake/table/table.sdf`: a 1.0 x 1.2 x 0.05 m table top with a `table_top_surface` frame.

Nothing here refers to `package://drake_models`, and parsing needs no network.
"""

from __future__ import annotations

import contextlib
import os
import typing
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder, ProximityProperties, SceneGraph
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from flexdrake.core.resources import models_dir

MODELS_DIR: Path = models_dir()
"""The models folder, which holds `package.xml` (package `flexdrake`): the checkout's top-level `models/`, or its
copy inside an installed wheel (`flexdrake.core.resources.models_dir`)."""

PACKAGE_NAME: str = "flexdrake"
UR5E_URL: str = "package://flexdrake/ur5e/ur5e.urdf"
TABLE_URL: str = "package://flexdrake/table/table.sdf"


class DhParameters(typing.NamedTuple):
    """Standard Denavit–Hartenberg parameters of a serial arm, one entry per joint.

    Link i's transform is T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), with theta_i the joint angle.
    """

    a: np.ndarray  # m, offset along x_i
    d: np.ndarray  # m, offset along z_{i-1}
    alpha: np.ndarray  # rad, twist about x_i


def _read_only(values: list[float]) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.flags.writeable = False
    return array


UR5E_DH: DhParameters = DhParameters(
    a=_read_only([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]),
    d=_read_only([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]),
    alpha=_read_only([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]),
)
"""Universal Robots' published DH parameters of the UR5e (the kinematics of `ur5e.urdf`)."""

UR5E_HOME_Q: np.ndarray = _read_only([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
"""rad. Home configuration: upper arm up, forearm level, flange pointing down; read-only (copy to modify)."""

UR5E_JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

_NETWORK_ENV = "DRAKE_ALLOW_NETWORK"


def add_flexdrake_package(package_map: PackageMap) -> None:
    """Adds the `flexdrake` package (`MODELS_DIR/package.xml`) to `package_map`, unless already there.

    Raises:
        ValueError: if `package_map` already maps `flexdrake` to some other folder.
    """
    if package_map.Contains(PACKAGE_NAME):
        existing = Path(package_map.GetPath(PACKAGE_NAME)).resolve()
        if existing != MODELS_DIR:
            raise ValueError(
                f"package_map already maps {PACKAGE_NAME!r} to {str(existing)!r}, not to {str(MODELS_DIR)!r}"
            )
        return
    package_map.AddPackageXml(str(MODELS_DIR / "package.xml"))


@contextlib.contextmanager
def _environment_variable(key: str, value: str) -> Iterator[None]:
    old = os.environ.get(key)
    os.environ[key] = value
    try:
        yield
    finally:
        if old is None:
            del os.environ[key]
        else:
            os.environ[key] = old


def make_parser(plant: MultibodyPlant, scene_graph: SceneGraph | None = None) -> Parser:
    """Returns a Parser for `plant` (and `scene_graph`) whose package map includes `flexdrake`.

    Works with the network denied (`DRAKE_ALLOW_NETWORK=none`). A pip-installed Drake registers its
    `drake_models` package as a remote download in every new Parser, and with the network denied and no cached
    copy that registration itself throws. In that case the Parser is made with the `package_map` network
    component allowed for the duration of the constructor only, and `drake_models` is then removed from its
    package map, so nothing can be downloaded: a `package://drake_models` URL fails as an unknown package.
    """
    try:
        parser = Parser(plant, scene_graph)
    except RuntimeError as error:
        if _NETWORK_ENV not in str(error):
            raise
        with _environment_variable(_NETWORK_ENV, "package_map"):
            parser = Parser(plant, scene_graph)
        if parser.package_map().Contains("drake_models"):
            parser.package_map().Remove("drake_models")
    add_flexdrake_package(parser.package_map())
    return parser


def _add_welded_model(
    plant: MultibodyPlant, *, url: str, name: str, body_frame: str, X_WF: RigidTransform
) -> ModelInstanceIndex:
    if plant.HasModelInstanceNamed(name):
        raise ValueError(f"the plant already has a model instance named name={name!r}")
    parser = make_parser(plant)
    parser.SetAutoRenaming(True)  # so that a second copy parses; it is renamed to `name` just below
    (model,) = parser.AddModels(url=url)
    if plant.GetModelInstanceName(model) != name:
        plant.RenameModelInstance(model, name)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(body_frame, model), X_WF)
    return model


def AddUr5e(plant: MultibodyPlant, *, X_WB: RigidTransform | None = None, name: str = "ur5e") -> ModelInstanceIndex:
    """Adds a UR5e (`package://flexdrake/ur5e/ur5e.urdf`) to `plant`, welding its `base_link` to the world.

    The model has six actuated revolute joints (`UR5E_JOINT_NAMES`, actuators with UR's effort limits) and a
    `flange` frame at DH frame 6. Call before `plant.Finalize()`. Geometry is registered if `plant` is
    registered with a SceneGraph.

    Args:
        plant: the (unfinalised) plant to add to.
        X_WB: pose of `base_link` in the world; identity if None.
        name: name of the new model instance.

    Raises:
        ValueError: if `plant` already has a model instance called `name`.
    """
    return _add_welded_model(
        plant, url=UR5E_URL, name=name, body_frame="base_link", X_WF=RigidTransform() if X_WB is None else X_WB
    )


def AddTable(plant: MultibodyPlant, *, X_WT: RigidTransform, name: str = "table") -> ModelInstanceIndex:
    """Adds the table (`package://flexdrake/table/table.sdf`) to `plant`, welding its `table_top` to the world.

    `table_top`'s frame T is the centre of the 1.0 x 1.2 x 0.05 m box; the top face's centre is the frame
    `table_top_surface`, 0.025 m above T along T's z axis.

    Args:
        plant: the (unfinalised) plant to add to.
        X_WT: pose of `table_top` (the box centre) in the world.
        name: name of the new model instance.

    Raises:
        ValueError: if `plant` already has a model instance called `name`.
    """
    return _add_welded_model(plant, url=TABLE_URL, name=name, body_frame="table_top", X_WF=X_WT)


SURFACE_SHAPES = ("box", "cylinder")
"""The shapes `AddContactSurface` builds."""
SURFACE_COLOR = np.array([0.55, 0.42, 0.30, 1.0])
"""The table's colour (table.sdf, RGBA), for every surface."""


def AddContactSurface(
    plant: MultibodyPlant,
    *,
    X_WS: RigidTransform,
    shape: str = "box",
    size: tuple[float, float, float] = (1.0, 1.2, 0.05),
    radius: float = 0.3,
    stiffness: float = 1e6,
    dissipation: float = 5.0,
    friction: float = 0.5,
    name: str = "surface",
) -> None:
    """Registers a fixed surface to push on, on the world body: its collision and illustration geometry.

    The surface frame S is on the surface, z along its outward normal, x and y in it:
    - "box": a `size` (x, y, z) box whose top face's centre is S (the table's geometry, with other contact
      properties);
    - "cylinder": a cylinder of `radius` and length `size[0]`, its axis along S's x, its highest line through S's
      origin (below S: the centre is at −radius along S's z). Sliding along S's y goes over the curve, the normal
      turning by y/radius (rad).

    Contact is point contact (the probe is a sphere), with `stiffness` (N/m, Drake's point_contact_stiffness,
    combined in series with the probe's), `dissipation` (s/m, Hunt–Crossley) and Coulomb `friction` (static =
    dynamic, combined with the probe's by Drake's rule).

    Raises:
        ValueError: naming the argument, its value and what was expected.
    """
    if shape not in SURFACE_SHAPES:
        raise ValueError(f"AddContactSurface: shape={shape!r}; expected one of {SURFACE_SHAPES}")
    for key, value in (("stiffness", stiffness), ("dissipation", dissipation), ("friction", friction)):
        positive = key == "stiffness"
        if not (np.isfinite(value) and (value > 0 if positive else value >= 0)):
            kind = "positive" if positive else "non-negative"
            raise ValueError(f"AddContactSurface: {key}={value!r}; expected a finite {kind} number")
    if shape == "box":
        geometry = Box(*size)
        X_SG = RigidTransform([0.0, 0.0, -size[2] / 2.0])
    else:
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"AddContactSurface: radius={radius!r}; expected a positive length (m)")
        geometry = Cylinder(radius, size[0])
        X_SG = RigidTransform(RotationMatrix.MakeYRotation(np.pi / 2.0), [0.0, 0.0, -radius])  # axis z → S's x
    X_WG = X_WS @ X_SG
    props = ProximityProperties()
    props.AddProperty("material", "coulomb_friction", CoulombFriction(friction, friction))
    props.AddProperty("material", "point_contact_stiffness", float(stiffness))
    props.AddProperty("material", "hunt_crossley_dissipation", float(dissipation))
    body = plant.world_body()
    plant.RegisterCollisionGeometry(body, X_WG, geometry, f"{name}_collision", props)
    plant.RegisterVisualGeometry(body, X_WG, geometry, f"{name}_visual", SURFACE_COLOR)


def inertia_scaled_pid_gains(
    plant: MultibodyPlant,
    arm: ModelInstanceIndex,
    control_plant: MultibodyPlant,
    q: np.ndarray,
    bandwidth: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(kp, ki, kd) for Drake's InverseDynamicsController on an arm-only `control_plant` holding an arm that
    carries a link the model does not know of: every joint gets a PID with a triple pole at `bandwidth` (rad/s),
    its gains scaled by the true/model joint inertia ratio at q (the link multiplies the wrist inertias ~60×)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, arm, q)
    control_context = control_plant.CreateDefaultContext()
    control_plant.SetPositions(control_context, q)
    arm_v = [
        plant.get_joint(j).velocity_start() for j in plant.GetJointIndices(arm) if plant.get_joint(j).num_velocities()
    ]
    ratio = np.diag(plant.CalcMassMatrix(context))[arm_v] / np.diag(control_plant.CalcMassMatrix(control_context))
    w = float(bandwidth)
    return 3 * w**2 * ratio, w**3 * ratio, 3 * w * ratio
