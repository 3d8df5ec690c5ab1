"""A position-servoed humanoid body in MuJoCo, built from any URDF and a record of constants.

The URDF's inertial tree is loaded by MuJoCo's own URDF reader (visual and collision meshes,
``<mimic>``, ``<transmission>`` and ``<gazebo>`` tags dropped: the body touches the world only
through its soles, a torso box and, in the pendulum mode, a bob). Then, with MjSpec:

- the root link gets a free joint (links above it, massless, are dropped);
- every movable joint that has a servo in the constants is limited to its range and driven by
  a torque motor; the other movable joints (fingers of a full description) are welded at zero;
  a coupled joint (NAO's RHipYawPitch) follows its leader through an equality constraint and
  has no motor of its own (one motor drives both);
- each sole frame gets a box whose bottom face lies in the frame's x-y plane, and a force and
  a torque sensor at the frame: the wrench the ground applies to the sole, in the sole frame;
- the torso gets an IMU site (orientation, gyro, accelerometer) and a massless box for strikes;
- the world gets a ground plane (settable friction) and, when asked, a pendulum rig.

Servo model: a DC motor driven by a saturated position loop. For joint i at stiffness s in
[0, 1], the motor torque is

    tau_i = s (clamp(kp_i (q_cmd_i - q_i), -tau_max_i, tau_max_i) - kd_i qdot_i),

the first term the position loop's drive, saturated at the stall torque tau_max (the supply
voltage), the second the motor's back-EMF damping. With kd = tau_max / w0 (w0 the no-load
speed) a saturated servo follows the motor's torque-speed line tau_max (1 - qdot / w0): it
cannot drive a joint faster than w0. In MuJoCo terms the drive is a position actuator (gain
s kp, force range +-s tau_max) and the damping is joint damping s kd (integrated implicitly):
the servo runs inside mj_step, with no Python in the physics loop. The rotor inertia seen at
the joint is the joint's armature. Commands outside the joint range are
clamped, non-finite or unknown ones refused.

Everything is in SI units and in the world frame (z up, ground at z = 0) unless a name says
otherwise. Stepping is deterministic: the same resets, commands and seeds give the same
outputs, bit for bit.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np

from ..core.contact import SoleWrench
from ..core.errors import IsmpcError

_FLOOR_BITS, _SOLE_BITS, _TORSO_BITS, _BOB_BITS = 1, 2, 4, 8
_PARK_POSITION_M = (0.0, 0.0, 50.0)  # where the pendulum rig waits, far from everything
_OPEN_ENDED_S = 1e9  # the duration of a wrench that lasts until the next change [s]
#: the largest model error on the whole-body CoM, per axis (SimOptions.com_offset_m) [m]
MAX_COM_OFFSET_M = 0.05


class BodyError(IsmpcError, ValueError):
    """A bad body description or command: carries the name, the value and the reason."""

    def __init__(self, name: str, value: object, reason: str) -> None:
        super().__init__(f"{name} = {value!r}: {reason}")
        self.name = name
        self.value = value
        self.reason = reason


@dataclass(frozen=True)
class SoleBox:
    """A sole's contact box, placed in the sole frame (its bottom face at z = 0).

    Attributes:
        frame: the URDF link of the sole frame (x forward, z up, at the bottom of the foot).
        center_xy_m: centre of the box in the sole frame [m].
        size_m: length (x), width (y) and thickness (z) [m].

    """

    frame: str
    center_xy_m: tuple[float, float]
    size_m: tuple[float, float, float]


@dataclass(frozen=True)
class Servo:
    """A joint's position servo and motor.

    Attributes:
        kp_nm_per_rad: position gain at stiffness 1 [N m/rad].
        kd_nms_per_rad: velocity gain at stiffness 1 [N m s/rad].
        torque_limit_nm: stall torque at the joint (at stiffness 1) [N m].
        no_load_speed_radps: joint speed at which the motor torque vanishes [rad/s].
        armature_kgm2: rotor inertia reflected at the joint [kg m^2].
        lower_rad: lower position limit [rad].
        upper_rad: upper position limit [rad].

    """

    kp_nm_per_rad: float
    kd_nms_per_rad: float
    torque_limit_nm: float
    no_load_speed_radps: float
    armature_kgm2: float
    lower_rad: float
    upper_rad: float

    def __post_init__(self) -> None:
        for name in ("kp_nm_per_rad", "kd_nms_per_rad", "armature_kgm2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise BodyError(name, value, "must be a finite number >= 0")
        for name in ("torque_limit_nm", "no_load_speed_radps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise BodyError(name, value, "must be a finite number > 0")
        if not (
            math.isfinite(self.lower_rad)
            and math.isfinite(self.upper_rad)
            and self.lower_rad <= self.upper_rad
        ):
            raise BodyError("limits", (self.lower_rad, self.upper_rad), "need lower <= upper")


@dataclass(frozen=True)
class BodyConstants:
    """What a body needs besides its URDF: soles, servos, sensors and fall thresholds.

    Attributes:
        root_link: the link that floats (the torso).
        soles: the left and the right sole boxes.
        servos: joint name -> servo, for every driven joint.
        joint_names: the robot's joint interface, in the order measurements are given.
        held_joints: interface joints a model may lump into a link, with the angle they are
            held at (reported as measured, commands to them validated and ignored).
        coupled_joints: (leader, follower) pairs driven by one motor: the follower has no
            servo of its own and follows the leader through an equality constraint.
        imu_position_m: IMU position in the root link frame [m].
        torso_box_center_m: centre of the torso's strike box in the root link frame [m].
        torso_box_half_size_m: its half sizes [m].
        fall_tilt_rad: the body has fallen when the root's z axis tilts more than this [rad].
        fall_height_m: or when the root link origin is lower than this [m].

    """

    root_link: str
    soles: tuple[SoleBox, SoleBox]
    servos: Mapping[str, Servo]
    joint_names: tuple[str, ...]
    held_joints: Mapping[str, float] = field(default_factory=dict)
    coupled_joints: tuple[tuple[str, str], ...] = ()
    imu_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torso_box_center_m: tuple[float, float, float] = (0.0, 0.0, 0.06)
    torso_box_half_size_m: tuple[float, float, float] = (0.05, 0.07, 0.06)
    fall_tilt_rad: float = math.radians(45.0)
    fall_height_m: float = 0.15

    def __post_init__(self) -> None:
        for name in self.joint_names:
            if (
                name not in self.servos
                and name not in self.held_joints
                and name not in {follower for _, follower in self.coupled_joints}
            ):
                raise BodyError("joint_names", name, "neither driven, coupled nor held")
        for leader, follower in self.coupled_joints:
            if leader not in self.servos:
                raise BodyError("coupled_joints", leader, "a leader needs a servo")
            if follower in self.servos:
                raise BodyError("coupled_joints", follower, "a follower has no servo")


@dataclass(frozen=True)
class SimOptions:
    """Physics settings of a body.

    Attributes:
        timestep_s: physics step [s] (at most 2 ms).
        friction: sliding friction coefficient of the soles on the ground (0: frictionless,
            the contacts then have no tangential force at all).
        condim: contact dimension (3: sliding friction; 4 adds torsional, 6 rolling).
        torsional_friction_m: torsional friction [m] (condim >= 4).
        contact_solref: MuJoCo solref of the sole contacts (time constant [s], damping ratio).
        contact_solimp: MuJoCo solimp of the sole contacts.
        gravity_mps2: gravity [m/s^2].
        gyro_noise_radps: standard deviation of the gyro noise [rad/s].
        accel_noise_mps2: standard deviation of the accelerometer noise [m/s^2].
        orientation_noise_rad: standard deviation of the orientation noise [rad] (a random
            rotation vector applied to the measured quaternion).
        seed: seed of the noise generator (reset restarts it).
        integrator: MuJoCo integrator name ("implicitfast", "implicit", "Euler", "RK4").
        mass_scale: a model error: every link's mass and inertia scaled by this (the
            pendulum's bob excluded; 1: the URDF's).
        com_offset_m: a model error: the whole-body centre of mass moved by this, in the root
            link frame [m], by moving the root link's own centre of mass by
            com_offset_m * total mass / root mass ((0, 0, 0): the URDF's).
        joint_noise_rad: standard deviation of the noise on the measured joint angles [rad]
            (the encoders; drawn after the IMU's, from the same generator).
        noise_per_instant: draw an observation's noise from a generator seeded with
            (seed, physics step index) instead of the one sequence: the noise of an instant
            then does not depend on how often or where else the body was observed (a node that
            also observes between sensor packets, or offers an instant again, sees the noise
            an offline loop sees at the same instants).

    """

    timestep_s: float = 0.001
    friction: float = 1.0
    condim: int = 3
    torsional_friction_m: float = 0.005
    contact_solref: tuple[float, float] = (0.01, 1.0)
    contact_solimp: tuple[float, float, float] = (0.9, 0.95, 0.001)
    gravity_mps2: float = 9.81
    gyro_noise_radps: float = 0.0
    accel_noise_mps2: float = 0.0
    orientation_noise_rad: float = 0.0
    seed: int = 0
    integrator: str = "implicitfast"
    mass_scale: float = 1.0
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    joint_noise_rad: float = 0.0
    noise_per_instant: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.timestep_s) and 1e-5 <= self.timestep_s <= 0.002):
            raise BodyError("timestep_s", self.timestep_s, "must be in [1e-5, 0.002] s")
        if not (math.isfinite(self.friction) and self.friction >= 0.0):
            raise BodyError("friction", self.friction, "must be a finite number >= 0")
        if self.condim not in (1, 3, 4, 6):
            raise BodyError("condim", self.condim, "must be 1, 3, 4 or 6")
        for name in (
            "gyro_noise_radps",
            "accel_noise_mps2",
            "orientation_noise_rad",
            "joint_noise_rad",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise BodyError(name, value, "must be a finite number >= 0")
        if not (math.isfinite(self.mass_scale) and 0.5 <= self.mass_scale <= 2.0):
            raise BodyError("mass_scale", self.mass_scale, "must be in [0.5, 2]")
        if len(self.com_offset_m) != 3 or not all(
            math.isfinite(v) and abs(v) <= MAX_COM_OFFSET_M for v in self.com_offset_m
        ):
            raise BodyError(
                "com_offset_m",
                self.com_offset_m,
                f"must be three finite numbers within +-{MAX_COM_OFFSET_M:g} m",
            )
        if not hasattr(mujoco.mjtIntegrator, f"mjINT_{self.integrator.upper()}"):
            raise BodyError("integrator", self.integrator, "not a MuJoCo integrator")


@dataclass(frozen=True)
class Pendulum:
    """A mass on a rod, released from an angle, that strikes the torso (the rig of Fig. 9).

    At ``release_s`` the rig is set up where the torso is: the pivot above the strike point,
    so that hanging vertically the bob would just touch the torso box; the bob is released at
    rest from ``angle_rad``, pulled back against ``direction_xy``, and hits the torso through a
    MuJoCo contact with the speed sqrt(2 g L (1 - cos angle)). Once it has left the torso for
    ``catch_after_s`` it is caught (parked away), as the experimenter does.

    Attributes:
        mass_kg: bob mass [kg] (the rod is massless).
        length_m: pivot to bob centre [m].
        angle_rad: release angle from the vertical [rad], in (0, pi/2].
        direction_xy: horizontal direction of the push (normalised).
        release_s: release time [s].
        radius_m: bob radius [m].
        strike_height_m: height of the strike above the torso box centre [m].
        catch_after_s: time after the end of the strike at which the bob is caught [s].

    """

    mass_kg: float
    length_m: float
    angle_rad: float
    direction_xy: tuple[float, float]
    release_s: float
    radius_m: float = 0.03
    strike_height_m: float = 0.0
    catch_after_s: float = 0.05

    def __post_init__(self) -> None:
        checks = (
            ("mass_kg", self.mass_kg, 1e-3, 100.0),
            ("length_m", self.length_m, 0.05, 5.0),
            ("angle_rad", self.angle_rad, 1e-3, math.pi / 2),
            ("release_s", self.release_s, 0.0, 1e6),
            ("radius_m", self.radius_m, 0.005, 0.2),
            ("catch_after_s", self.catch_after_s, 0.0, 10.0),
        )
        for name, value, low, high in checks:
            if not (math.isfinite(value) and low <= value <= high):
                raise BodyError(name, value, f"must be in [{low:g}, {high:g}]")
        if not (
            all(math.isfinite(v) for v in self.direction_xy)
            and math.hypot(*self.direction_xy) > 1e-9
        ):
            raise BodyError("direction_xy", self.direction_xy, "must be a non-zero vector")

    def impact_speed_mps(self, gravity_mps2: float = 9.81) -> float:
        """Speed of the bob at the bottom of its swing [m/s]."""
        return math.sqrt(2.0 * gravity_mps2 * self.length_m * (1.0 - math.cos(self.angle_rad)))


@dataclass(frozen=True)
class Wrench:
    """An external wrench on the root link over [start_s, start_s + duration_s).

    The force [N] acts at ``point_m`` in the root link frame or, when None, at the whole-body
    centre of mass (as the LIP's push does); the torque [N m] is added. World frame.
    """

    force_n: tuple[float, float, float]
    start_s: float
    duration_s: float
    torque_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    point_m: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        values = (
            *self.force_n,
            *self.torque_nm,
            self.start_s,
            self.duration_s,
            *(self.point_m or ()),
        )
        if not all(math.isfinite(v) for v in values) or self.duration_s < 0.0:
            raise BodyError("wrench", values, "must be finite, with a duration >= 0")


@dataclass(frozen=True)
class BodyObservation:
    """What the body measures at one instant (world frame, SI units).

    Attributes:
        t_s: body time [s].
        joint_names: the interface joint names (BodyConstants.joint_names).
        joint_positions_rad: measured angles, same order.
        joint_velocities_radps: measured speeds, same order (0 for held joints).
        imu_quaternion_wxyz: IMU (torso) orientation in the world.
        imu_angular_velocity_radps: gyro, in the IMU frame.
        imu_linear_acceleration_mps2: accelerometer (specific force, +g up at rest), IMU frame:
            the mean acceleration since the previous packet, as an IMU's on-board
            filter gives it (MuJoCo's instantaneous reading, taken in a fixed phase of the
            servos' transients, averages 2.2 m/s^2 upward over a walk's first 0.4 s).
        left_sole: ground wrench on the left sole.
        right_sole: ground wrench on the right sole.
        com_position_m: ground truth whole-body centre of mass.
        com_velocity_mps: its velocity.
        torso_position_m: root link origin.
        torso_quaternion_wxyz: root link orientation.
        fallen: the fall detector's verdict (latched).

    """

    t_s: float
    joint_names: tuple[str, ...]
    joint_positions_rad: np.ndarray
    joint_velocities_radps: np.ndarray
    imu_quaternion_wxyz: np.ndarray
    imu_angular_velocity_radps: np.ndarray
    imu_linear_acceleration_mps2: np.ndarray
    left_sole: SoleWrench
    right_sole: SoleWrench
    com_position_m: np.ndarray
    com_velocity_mps: np.ndarray
    torso_position_m: np.ndarray
    torso_quaternion_wxyz: np.ndarray
    fallen: bool

    def joint_position(self, name: str) -> float:
        """The measured angle of one joint [rad]."""
        return float(self.joint_positions_rad[self.joint_names.index(name)])


def clean_urdf(urdf_xml: str, root_link: str, keep_movable: set[str]) -> tuple[str, list[str]]:
    """The URDF text MuJoCo should read, and the movable joints welded.

    Drops visual and collision elements, ``<mimic>``, ``<transmission>``, ``<gazebo>`` and the
    massless links above ``root_link``; movable joints not in ``keep_movable`` become fixed;
    MuJoCo compiler options (keep every link as a body, no visuals, balanced inertias) are added.

    Raises:
        BodyError: no ``root_link``, or a link above it that carries mass or other children.

    """
    root = ET.fromstring(urdf_xml)
    links = {link.get("name"): link for link in root.findall("link")}
    if root_link not in links:
        raise BodyError("root_link", root_link, "no such link in the URDF")
    for link in links.values():
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for element in list(root):
        if element.tag in ("transmission", "gazebo", "mujoco"):
            root.remove(element)
    joints = root.findall("joint")
    parent_joint = {j.find("child").get("link"): j for j in joints}  # type: ignore[union-attr]
    child = root_link
    while child in parent_joint:  # drop the massless chain above the root
        joint = parent_joint[child]
        parent = joint.find("parent").get("link")  # type: ignore[union-attr]
        siblings = [j for j in joints if j.find("parent").get("link") == parent]  # type: ignore
        if links[parent].find("inertial") is not None or len(siblings) > 1:
            raise BodyError(
                "root_link", root_link, f"link {parent!r} above it has mass or other children"
            )
        root.remove(joint)
        root.remove(links[parent])
        child = parent
    welded = []
    for joint in root.findall("joint"):
        for mimic in joint.findall("mimic"):
            joint.remove(mimic)
        if (
            joint.get("type") in ("revolute", "continuous", "prismatic")
            and joint.get("name") not in keep_movable
        ):
            joint.set("type", "fixed")
            welded.append(str(joint.get("name")))
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(
        extension,
        "compiler",
        fusestatic="false",
        discardvisual="true",
        balanceinertia="true",
        strippath="true",
    )
    return ET.tostring(root, encoding="unicode"), welded


class MujocoBody:
    """A floating, position-servoed body: commands in, physics steps, measurements out.

    Attributes:
        constants: the body constants.
        options: the physics settings.
        model: the MjModel.
        data: the MjData.
        driven: names of the servoed joints (BodyConstants.servos present in the URDF).
        held: interface joints the model lumps (not in the URDF), with their angle.
        welded: movable URDF joints welded at zero.
        total_mass_kg: mass of the robot (the pendulum excluded).

    """

    def __init__(
        self,
        urdf_path: str | Path,
        constants: BodyConstants,
        options: SimOptions | None = None,
        pendulum: Pendulum | None = None,
    ) -> None:
        self.constants = constants
        self.options = options or SimOptions()
        self.pendulum = pendulum
        urdf_xml = Path(urdf_path).read_text()
        urdf_joints = {j.get("name") for j in ET.fromstring(urdf_xml).iter("joint")}
        coupled = {
            follower: leader
            for leader, follower in constants.coupled_joints
            if follower in urdf_joints
        }
        keep = {name for name in constants.servos if name in urdf_joints} | set(coupled)
        text, self.welded = clean_urdf(urdf_xml, constants.root_link, keep)
        spec = mujoco.MjSpec.from_string(text)
        self.driven = tuple(name for name in constants.servos if name in urdf_joints)
        self.held = {
            name: float(value)
            for name, value in constants.held_joints.items()
            if name not in urdf_joints
        }
        for name in constants.joint_names:
            if name not in urdf_joints and name not in self.held:
                raise BodyError("joint_names", name, "not in the URDF and not held")
        self._coupled = coupled
        self._build(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._index()
        self._command = np.zeros(len(self.driven))
        self._stiffness = np.ones(len(self.driven))
        self.set_stiffness(1.0)
        self._wrenches: list[Wrench] = []
        self._rng = np.random.default_rng(self.options.seed)
        self._fallen_at: float | None = None
        self.fall_reason = ""
        self._pendulum_state = "waiting"
        self._strike_end_s: float | None = None
        self.pendulum_strike: dict[str, float] = {}
        self.total_mass_kg = float(self.model.body_subtreemass[self._root_id])
        self._stale = True
        #: physics steps between two runs of the fall detector at most
        self.fall_check_steps = 10

    # ---------------------------------------------------------------- model building
    def _build(self, spec: mujoco.MjSpec) -> None:
        c, o = self.constants, self.options
        spec.option.timestep = o.timestep_s
        spec.option.gravity = [0.0, 0.0, -o.gravity_mps2]
        spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{o.integrator.upper()}")
        spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
        root = spec.body(c.root_link)
        if root is None or root.parent.name != "world":
            raise BodyError("root_link", c.root_link, "is not the URDF's root after cleaning")
        root.add_freejoint(name="root")
        if o.mass_scale != 1.0 or any(o.com_offset_m):
            self._model_errors(spec, root)
        for name in self.driven:
            servo = c.servos[name]
            joint = spec.joint(name)
            joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            joint.range = [servo.lower_rad, servo.upper_rad]
            joint.armature = servo.armature_kgm2
            joint.damping = [0.0, 0.0, 0.0]
            joint.frictionloss = 0.0
            # MuJoCo's URDF reader turns <limit effort> into a joint torque cap (NAO's URDFs:
            # 3.02 / 3.35 N m); the servo's own force range is the only torque limit
            joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
            actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            actuator.forcerange = [-servo.torque_limit_nm, servo.torque_limit_nm]
        for follower, leader in self._coupled.items():
            servo = c.servos[leader]
            joint = spec.joint(follower)
            joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            joint.range = [servo.lower_rad, servo.upper_rad]
            spec.add_equality(
                type=mujoco.mjtEq.mjEQ_JOINT,
                name1=follower,
                name2=leader,
                objtype=mujoco.mjtObj.mjOBJ_JOINT,
                solref=[0.002, 1.0],
            )
        floor = spec.worldbody.add_geom(
            name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 1.0]
        )
        floor.contype, floor.conaffinity = _FLOOR_BITS, _SOLE_BITS | _TORSO_BITS
        condim = o.condim if o.friction > 0.0 else 1  # frictionless: normal force only
        floor.friction = [o.friction, o.torsional_friction_m, 1e-4]
        floor.condim = condim
        for sole in c.soles:
            body = spec.body(sole.frame)
            if body is None:
                raise BodyError("soles", sole.frame, "no such link in the URDF")
            length, width, thickness = sole.size_m
            geom = body.add_geom(
                name=f"{sole.frame}_box",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[length / 2, width / 2, thickness / 2],
                pos=[sole.center_xy_m[0], sole.center_xy_m[1], thickness / 2],
            )
            geom.mass, geom.density = 0.0, 0.0
            geom.contype, geom.conaffinity = _SOLE_BITS, _FLOOR_BITS
            geom.friction = [o.friction, o.torsional_friction_m, 1e-4]
            geom.condim = condim
            geom.solref, geom.solimp = list(o.contact_solref), [*o.contact_solimp, 0.5, 2.0]
            body.add_site(name=f"{sole.frame}_site")
            spec.add_sensor(
                name=f"{sole.frame}_force",
                type=mujoco.mjtSensor.mjSENS_FORCE,
                objtype=mujoco.mjtObj.mjOBJ_SITE,
                objname=f"{sole.frame}_site",
            )
            spec.add_sensor(
                name=f"{sole.frame}_torque",
                type=mujoco.mjtSensor.mjSENS_TORQUE,
                objtype=mujoco.mjtObj.mjOBJ_SITE,
                objname=f"{sole.frame}_site",
            )
        box = root.add_geom(
            name="torso_box",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(c.torso_box_half_size_m),
            pos=list(c.torso_box_center_m),
        )
        box.mass, box.density = 0.0, 0.0
        box.contype, box.conaffinity = _TORSO_BITS, _FLOOR_BITS | _BOB_BITS
        root.add_site(name="imu", pos=list(c.imu_position_m))
        for name, kind in (
            ("imu_quat", mujoco.mjtSensor.mjSENS_FRAMEQUAT),
            ("imu_gyro", mujoco.mjtSensor.mjSENS_GYRO),
        ):  # the accelerometer is the site's mean acceleration (_mean_specific_force)
            spec.add_sensor(name=name, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")
        for name, kind in (
            ("com_pos", mujoco.mjtSensor.mjSENS_SUBTREECOM),
            ("com_vel", mujoco.mjtSensor.mjSENS_SUBTREELINVEL),
        ):
            spec.add_sensor(
                name=name, type=kind, objtype=mujoco.mjtObj.mjOBJ_BODY, objname=c.root_link
            )
        if self.pendulum is not None:
            p = self.pendulum
            rig = spec.worldbody.add_body(
                name="pendulum_pivot", mocap=True, pos=list(_PARK_POSITION_M)
            )
            arm = rig.add_body(name="pendulum_arm")
            arm.add_joint(
                name="pendulum_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1.0, 0.0, 0.0]
            )
            bob = arm.add_geom(
                name="pendulum_bob",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[p.radius_m, 0.0, 0.0],
                pos=[0.0, 0.0, -p.length_m],
            )
            bob.mass = p.mass_kg
            bob.contype, bob.conaffinity = _BOB_BITS, _TORSO_BITS
            bob.condim = 3
            bob.friction = [0.3, 0.005, 1e-4]

    def _model_errors(self, spec: mujoco.MjSpec, root: mujoco.MjsBody) -> None:
        """Scale the links' masses and inertias, move the whole-body CoM (SimOptions)."""
        o = self.options
        links = [body for body in spec.bodies if body.name != "world"]  # no pendulum yet
        for body in links:
            body.mass = body.mass * o.mass_scale
            if np.all(np.isfinite(body.fullinertia)):
                body.fullinertia = np.asarray(body.fullinertia) * o.mass_scale
            else:
                body.inertia = np.asarray(body.inertia) * o.mass_scale
        if any(o.com_offset_m):
            total = sum(body.mass for body in links)
            if root.mass <= 0.0:
                raise BodyError("com_offset_m", o.com_offset_m, "the root link has no mass")
            root.ipos = np.asarray(root.ipos) + np.asarray(o.com_offset_m) * total / root.mass

    def _index(self) -> None:
        m = self.model
        self._root_id = m.body(self.constants.root_link).id
        adr = m.jnt_qposadr[m.joint("root").id]
        self._root_qpos = slice(adr, adr + 7)
        vadr = m.jnt_dofadr[m.joint("root").id]
        self._root_qvel = slice(vadr, vadr + 6)
        self._qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in self.driven], dtype=int)
        self._vadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in self.driven], dtype=int)
        if [m.actuator(n).id for n in self.driven] != list(range(len(self.driven))):
            raise BodyError("actuators", self.driven, "must be the first, in order")
        servos = [self.constants.servos[n] for n in self.driven]
        self._kp = np.array([s.kp_nm_per_rad for s in servos])
        self._kd = np.array([s.kd_nms_per_rad for s in servos])
        self._tau_max = np.array([s.torque_limit_nm for s in servos])
        self._lower = np.array([s.lower_rad for s in servos])
        self._upper = np.array([s.upper_rad for s in servos])
        self._driven_index = {name: i for i, name in enumerate(self.driven)}
        self._measured = []  # interface joint -> ("q", qpos adr, dof adr) or ("held", angle)
        for name in self.constants.joint_names:
            if name in self.held:
                self._measured.append((None, None, self.held[name]))
            else:
                jid = m.joint(name).id
                self._measured.append((int(m.jnt_qposadr[jid]), int(m.jnt_dofadr[jid]), 0.0))

        def sensor(name: str) -> slice:
            s = m.sensor(name)
            return slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))

        self._s = {name: sensor(name) for name in ("imu_quat", "imu_gyro", "com_pos", "com_vel")}
        for sole, side in zip(self.constants.soles, ("left", "right")):
            self._s[f"{side}_force"] = sensor(f"{sole.frame}_force")
            self._s[f"{side}_torque"] = sensor(f"{sole.frame}_torque")
        self._sole_body = [m.body(s.frame).id for s in self.constants.soles]
        self._imu_site = m.site("imu").id
        #: the IMU site's (time, world velocity, mean specific force) at the last observation
        self._imu_last: tuple[float, np.ndarray, np.ndarray | None] | None = None
        if self.pendulum is not None:
            self._mocap = int(m.body_mocapid[m.body("pendulum_pivot").id])
            jid = m.joint("pendulum_hinge").id
            self._hinge_q = int(m.jnt_qposadr[jid])
            self._hinge_v = int(m.jnt_dofadr[jid])
            self._bob_geom = m.geom("pendulum_bob").id
            self._torso_geom = m.geom("torso_box").id
            self._bob_body = m.body("pendulum_arm").id

    # ---------------------------------------------------------------- state
    @property
    def time_s(self) -> float:
        """Body time [s]."""
        return float(self.data.time)

    @property
    def fallen(self) -> bool:
        """True once the fall detector has fired (latched until reset)."""
        return self._fallen_at is not None

    @property
    def fall_time_s(self) -> float | None:
        """When the fall was detected [s] (None when standing)."""
        return self._fallen_at

    def reset(
        self,
        joint_positions: Mapping[str, float] | None = None,
        sole_midpoint_xy_m: tuple[float, float] = (0.0, 0.0),
        yaw_rad: float = 0.0,
        stiffness: float = 1.0,
    ) -> None:
        """Rest the body on the ground in a posture, the servos holding it.

        The root is level at ``yaw_rad``; it is placed so that the lower sole touches the
        ground and the midpoint of the sole frames is at ``sole_midpoint_xy_m``. The joint
        commands become the posture. Time, wrenches, the pendulum, the fall detector and the
        noise generator restart.

        Raises:
            BodyError: an unknown joint, a non-finite angle or stiffness.

        """
        mujoco.mj_resetData(self.model, self.data)
        self._command[:] = 0.0
        if joint_positions:
            self.set_joint_commands(joint_positions)
        self.set_stiffness(stiffness)
        d = self.data
        d.qpos[self._qadr] = self._command
        for follower, leader in self._coupled.items():
            d.qpos[self.model.jnt_qposadr[self.model.joint(follower).id]] = self._command[
                self._driven_index[leader]
            ]
        half = 0.5 * float(yaw_rad)
        d.qpos[self._root_qpos] = [0.0, 0.0, 0.0, math.cos(half), 0.0, 0.0, math.sin(half)]
        mujoco.mj_kinematics(self.model, d)
        soles = d.xpos[self._sole_body]
        offset = np.array([sole_midpoint_xy_m[0], sole_midpoint_xy_m[1], 0.0])
        offset -= [soles[:, 0].mean(), soles[:, 1].mean(), soles[:, 2].min()]
        d.qpos[self._root_qpos.start : self._root_qpos.start + 3] += offset
        self._wrenches = []
        self._rng = np.random.default_rng(self.options.seed)
        self._fallen_at = None
        self.fall_reason = ""
        self._pendulum_state = "waiting"
        self._strike_end_s = None
        self.pendulum_strike = {}
        if self.pendulum is not None:
            d.mocap_pos[self._mocap] = _PARK_POSITION_M
            d.qpos[self._hinge_q] = self.pendulum.angle_rad
        mujoco.mj_forward(self.model, d)
        self._stale = False
        self._imu_last = (float(d.time), self._imu_velocity(), None)

    def _imu_velocity(self) -> np.ndarray:
        """The IMU site's linear velocity in the world now [m/s]."""
        out = np.zeros(6)
        mujoco.mj_objectVelocity(
            self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._imu_site, out, 0
        )
        return out[3:]

    def _mean_specific_force(self, packet: bool = True) -> np.ndarray:
        """The accelerometer: the mean acceleration since the last packet, IMU frame.

        (v_now - v_then) / (t_now - t_then) minus gravity, turned into the site's frame now;
        the same packet instant asked again, or an observation between packets, gives the
        last packet's reading.
        """
        t = float(self.data.time)
        last = self._imu_last
        elapsed = None if last is None else t - last[0]
        if last is not None and last[2] is not None and (not packet or elapsed <= 1e-12):
            return last[2].copy()  # between packets, or the same packet asked again
        velocity = self._imu_velocity()
        rotation = self.data.site_xmat[self._imu_site].reshape(3, 3)
        gravity = self.model.opt.gravity
        if elapsed is None or elapsed <= 1e-12:
            force = rotation.T @ -gravity  # no interval yet: the reading at rest
        else:
            force = rotation.T @ ((velocity - last[1]) / elapsed - gravity)
        self._imu_last = (t, velocity, force)
        return force.copy()

    def _sync(self) -> None:
        """Recompute the derived quantities (sensors, frames) at the current state.

        mj_step evaluates sensors before it integrates: after a step they describe the state
        one physics step earlier. Outputs call this first, so they describe `time_s` itself;
        it changes no state (the next step's solver starts from the same warm start).
        """
        if self._stale:
            mujoco.mj_forward(self.model, self.data)
            self._stale = False

    # ---------------------------------------------------------------- inputs
    def set_joint_commands(self, positions: Mapping[str, float]) -> dict[str, float]:
        """Command joint angles [rad] by name (the joints not named keep their command).

        Angles beyond a joint's range are clamped; held (lumped) joints are checked and
        ignored; a coupled follower must equal its leader's command in the same call (1e-6
        rad) or, alone, its leader's current command.

        Returns:
            name -> the clamped angle, for the commands that were clamped.

        Raises:
            BodyError: an unknown name, a non-finite angle, a follower that disagrees with its
                leader. Nothing of the call is applied then.

        """
        new, clamped = self._validated(positions)
        self._command = new
        self.data.ctrl[: new.size] = new  # the motors were added first, in `driven` order
        return clamped

    def check_joint_commands(self, positions: Mapping[str, float]) -> dict[str, float]:
        """What set_joint_commands would clamp, without applying anything.

        Raises:
            BodyError: as set_joint_commands.

        """
        return self._validated(positions)[1]

    def _validated(self, positions: Mapping[str, float]) -> tuple[np.ndarray, dict[str, float]]:
        """The command vector a call would set, and the angles it clamps (BodyError if bad)."""
        new = self._command.copy()
        clamped: dict[str, float] = {}
        pending: dict[str, float] = {}
        for name, value in positions.items():
            try:
                angle = float(value)
            except (TypeError, ValueError):
                raise BodyError(name, value, "not a number") from None
            if not math.isfinite(angle):
                raise BodyError(name, angle, "not finite")
            if name in self._driven_index:
                i = self._driven_index[name]
                new[i] = min(max(angle, self._lower[i]), self._upper[i])
                if new[i] != angle:
                    clamped[name] = float(new[i])
            elif name in self._coupled:
                pending[name] = angle
            elif name in self.held or name in self.constants.joint_names:
                continue  # lumped into a link, or coupled in the description only
            else:
                raise BodyError(name, value, "unknown joint")
        for follower, angle in pending.items():
            i = self._driven_index[self._coupled[follower]]
            leader = min(max(angle, self._lower[i]), self._upper[i])
            if abs(leader - new[i]) > 1e-6:
                raise BodyError(
                    follower,
                    angle,
                    f"differs from {self._coupled[follower]} ({new[i]!r}): one motor drives both",
                )
        return new, clamped

    def set_stiffness(self, stiffness: float | Mapping[str, float]) -> None:
        """Motor stiffness in [0, 1] (0 limp, 1 full): one value for all, or by joint name.

        Values outside [0, 1] are clamped.

        Raises:
            BodyError: an unknown name or a non-finite value.

        """
        items = (
            stiffness.items()
            if isinstance(stiffness, Mapping)
            else [(name, stiffness) for name in self.driven]
        )
        new = self._stiffness.copy()
        for name, value in items:
            try:
                level = float(value)
            except (TypeError, ValueError):
                raise BodyError(f"stiffness[{name}]", value, "not a number") from None
            if not math.isfinite(level):
                raise BodyError(f"stiffness[{name}]", level, "not finite")
            target = self._coupled.get(name, name)
            if target in self._driven_index:
                new[self._driven_index[target]] = min(max(level, 0.0), 1.0)
            elif name not in self.held and name not in self.constants.joint_names:
                raise BodyError(f"stiffness[{name}]", value, "unknown joint")
        self._stiffness = new
        m, n = self.model, new.size
        m.actuator_gainprm[:n, 0] = new * self._kp
        m.actuator_biasprm[:n, 1] = -new * self._kp
        m.actuator_forcerange[:n, 0] = -new * self._tau_max
        m.actuator_forcerange[:n, 1] = new * self._tau_max
        m.dof_damping[self._vadr] = new * self._kd

    def joint_commands(self) -> dict[str, float]:
        """The current joint commands (driven joints) [rad]."""
        return {name: float(v) for name, v in zip(self.driven, self._command)}

    def apply_wrench(self, wrench: Wrench) -> None:
        """Schedule an external wrench on the root link (see Wrench)."""
        self._wrenches.append(wrench)

    def set_wrench_from(
        self,
        start_s: float,
        force_n: tuple[float, float, float],
        torque_nm: tuple[float, float, float] = (0.0, 0.0, 0.0),
        point_m: tuple[float, float, float] | None = None,
    ) -> None:
        """The external wrench is this one from start_s on, until the next change.

        The semantics of a stream of pushes (lip_plant_node's ``external_wrench``): each call
        ends the wrenches scheduled before it at start_s and drops those that start later
        than it; a zero wrench only ends the others.

        Raises:
            BodyError: a value not finite.

        """
        change = Wrench(tuple(force_n), float(start_s), 0.0, tuple(torque_nm), point_m)
        kept: list[Wrench] = []
        for w in self._wrenches:
            if w.start_s >= change.start_s:
                continue
            end = min(w.start_s + w.duration_s, change.start_s)
            kept.append(Wrench(w.force_n, w.start_s, end - w.start_s, w.torque_nm, w.point_m))
        if any(change.force_n) or any(change.torque_nm):
            kept.append(replace(change, duration_s=_OPEN_ENDED_S))
        self._wrenches = kept
        self.data.xfrc_applied[self._root_id] = 0.0  # recomputed at the next step if active

    # ---------------------------------------------------------------- stepping
    def step(self, duration_s: float) -> None:
        """Advance the physics by duration_s [s] (rounded to whole physics steps).

        Raises:
            BodyError: duration_s not finite or negative.

        """
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise BodyError("duration_s", duration_s, "must be a finite number >= 0")
        self.step_to(self.time_s + duration_s)

    def step_to(self, t_s: float) -> None:
        """Advance the physics to the physics step nearest t_s [s] (no-op when past it).

        The physics runs in chunks of at most `fall_check_steps` steps inside MuJoCo; the fall
        detector runs after each chunk, and the steps with an active wrench or a pendulum in
        flight are taken one by one.
        """
        dt = self.options.timestep_s
        steps = int(round((t_s - self.time_s) / dt))
        while steps > 0:
            chunk = min(steps, self.fall_check_steps, self._steps_to_next_event())
            if chunk <= 1 or self._needs_single_steps():
                self._single_step()
                chunk = 1
            else:
                mujoco.mj_step(self.model, self.data, chunk)
            steps -= chunk
            self._stale = True
            if self._fallen_at is None:
                self._detect_fall()

    def _needs_single_steps(self) -> bool:
        t = self.data.time
        half = 0.5 * self.options.timestep_s
        if any(w.start_s <= t + half for w in self._wrenches):
            return True
        if self.pendulum is None:
            return False
        if self._pendulum_state == "waiting":
            return t + half >= self.pendulum.release_s
        if self._pendulum_state == "released" and self._strike_end_s is not None:
            return t + half >= self._strike_end_s + self.pendulum.catch_after_s
        return self._pendulum_state in ("swinging", "striking")

    def _steps_to_next_event(self) -> int:
        """Physics steps until the next wrench starts or the pendulum changes state."""
        dt = self.options.timestep_s
        t = self.data.time
        events = [w.start_s for w in self._wrenches]
        if self.pendulum is not None and self._pendulum_state == "waiting":
            events.append(self.pendulum.release_s)
        elif self._pendulum_state == "released" and self._strike_end_s is not None:
            assert self.pendulum is not None
            events.append(self._strike_end_s + self.pendulum.catch_after_s)
        ahead = [e - t for e in events if e - t > 0.5 * dt]
        return int(math.ceil(min(ahead) / dt - 1e-9)) if ahead else 1 << 30

    def _single_step(self) -> None:
        if self._wrenches:
            self._external_wrench()
        if self.pendulum is not None:
            self._pendulum_step()
        mujoco.mj_step(self.model, self.data)

    def _external_wrench(self) -> None:
        d = self.data
        applied = d.xfrc_applied[self._root_id]
        applied[:] = 0.0
        t = d.time
        self._wrenches = [w for w in self._wrenches if t < w.start_s + w.duration_s]
        for w in self._wrenches:
            if w.start_s <= t < w.start_s + w.duration_s:
                force = np.asarray(w.force_n, dtype=float)
                if w.point_m is None:
                    point = d.subtree_com[self._root_id]
                else:
                    point = d.xpos[self._root_id] + d.xmat[self._root_id].reshape(
                        3, 3
                    ) @ np.asarray(w.point_m, dtype=float)
                applied[:3] += force
                applied[3:] += np.asarray(w.torque_nm, dtype=float) + np.cross(
                    point - d.xipos[self._root_id], force
                )

    def _pendulum_step(self) -> None:
        p, d = self.pendulum, self.data
        assert p is not None
        if self._pendulum_state == "waiting":
            d.qpos[self._hinge_q] = p.angle_rad
            d.qvel[self._hinge_v] = 0.0
            if d.time + 0.5 * self.options.timestep_s >= p.release_s:
                self._arm_pendulum()
        elif self._pendulum_state in ("swinging", "striking"):
            if self._pendulum_state == "swinging":  # the speed peaks as the strike begins
                self._peak_speed = max(self._peak_speed, self._bob_speed())
            touching = any(
                {int(c.geom1), int(c.geom2)} == {self._bob_geom, self._torso_geom}
                for c in d.contact[: d.ncon]
            )
            if touching and self._pendulum_state == "swinging":
                self._pendulum_state = "striking"
                self.pendulum_strike["contact_s"] = float(d.time)
                # contacts are seen one step late: the speed before the strike is the peak
                self.pendulum_strike["bob_speed_before_mps"] = self._peak_speed
            elif not touching and self._pendulum_state == "striking":
                self._pendulum_state = "released"
                self._strike_end_s = float(d.time)
                self.pendulum_strike["end_s"] = float(d.time)
                self.pendulum_strike["bob_speed_after_mps"] = self._bob_speed()
        elif self._pendulum_state == "released":
            assert self._strike_end_s is not None
            if d.time >= self._strike_end_s + p.catch_after_s:
                d.mocap_pos[self._mocap] = _PARK_POSITION_M
                self._pendulum_state = "caught"

    def _bob_speed(self) -> float:
        """Signed bob speed along the push direction [m/s]."""
        assert self.pendulum is not None
        return -float(self.data.qvel[self._hinge_v]) * self.pendulum.length_m  # theta decreases

    def _arm_pendulum(self) -> None:
        """Set the rig up at the torso and release the bob from rest."""
        p, d = self.pendulum, self.data
        assert p is not None
        push = np.array([*p.direction_xy, 0.0]) / math.hypot(*p.direction_xy)
        rotation = d.xmat[self._root_id].reshape(3, 3)
        center = d.xpos[self._root_id] + rotation @ np.asarray(self.constants.torso_box_center_m)
        half = np.asarray(self.constants.torso_box_half_size_m)
        reach = float(np.sum(np.abs(rotation.T @ push) * half))  # box extent along the push
        bob_at_rest = center - push * (reach + p.radius_m) + [0.0, 0.0, p.strike_height_m]
        axis = np.cross([0.0, 0.0, 1.0], push)
        frame = np.column_stack([axis, np.cross([0.0, 0.0, 1.0], axis), [0.0, 0.0, 1.0]])
        quaternion = np.zeros(4)
        mujoco.mju_mat2Quat(quaternion, frame.reshape(-1))
        d.mocap_pos[self._mocap] = bob_at_rest + [0.0, 0.0, p.length_m]
        d.mocap_quat[self._mocap] = quaternion
        d.qpos[self._hinge_q] = p.angle_rad
        d.qvel[self._hinge_v] = 0.0
        self._pendulum_state = "swinging"
        self._peak_speed = 0.0
        self.pendulum_strike["release_s"] = float(d.time)

    def _detect_fall(self) -> None:
        d = self.data
        z_axis_z = float(d.xmat[self._root_id][8])
        tilt = math.acos(min(max(z_axis_z, -1.0), 1.0))
        height = float(d.xpos[self._root_id][2])
        if tilt > self.constants.fall_tilt_rad:
            self.fall_reason = f"torso tilt {math.degrees(tilt):.1f} deg"
        elif height < self.constants.fall_height_m:
            self.fall_reason = f"torso height {height:.3f} m"
        else:
            return
        self._fallen_at = float(d.time)

    # ---------------------------------------------------------------- outputs
    def sole_wrench(self, side: int) -> SoleWrench:
        """The ground's wrench on a sole (0 left, 1 right), in the sole frame, about its origin.

        MuJoCo's force/torque sensors give the force the sole body receives from the foot (the
        sole box is massless, so it is minus the ground's force on it).
        """
        self._sync()
        name = "left" if side == 0 else "right"
        sd = self.data.sensordata
        return SoleWrench(
            -sd[self._s[f"{name}_force"]].copy(), -sd[self._s[f"{name}_torque"]].copy()
        )

    def sole_pose(self, side: int) -> tuple[np.ndarray, np.ndarray]:
        """Position [m] and rotation matrix of a sole frame (0 left, 1 right), world."""
        self._sync()
        body = self._sole_body[side]
        return self.data.xpos[body].copy(), self.data.xmat[body].reshape(3, 3).copy()

    def com(self) -> tuple[np.ndarray, np.ndarray]:
        """Ground truth whole-body CoM position [m] and velocity [m/s], world."""
        self._sync()
        sd = self.data.sensordata
        return sd[self._s["com_pos"]].copy(), sd[self._s["com_vel"]].copy()

    def zmp(self, min_force_n: float = 1.0) -> np.ndarray | None:
        """The ZMP (x, y) [m] of the ground reaction on both soles, None when in flight."""
        total_f = np.zeros(3)
        total_m = np.zeros(3)  # moment about the world origin
        for side in (0, 1):
            w = self.sole_wrench(side)
            position, rotation = self.sole_pose(side)
            force = rotation @ w.force_n
            total_f += force
            total_m += rotation @ w.torque_nm + np.cross(position, force)
        if total_f[2] < min_force_n:
            return None
        return np.array([-total_m[1] / total_f[2], total_m[0] / total_f[2]])

    def observe(self, packet: bool = True) -> BodyObservation:
        """Measure everything now (IMU noise drawn from the seeded generator).

        ``packet``: this observation is a sensor packet, so the accelerometer's mean is taken
        since the previous packet; an observation between packets (ground truth only) holds
        the last packet's reading.
        """
        self._sync()
        d, o = self.data, self.options
        sd = d.sensordata
        q = np.array([d.qpos[a] if a is not None else held for a, _, held in self._measured])
        qd = np.array([d.qvel[v] if v is not None else 0.0 for _, v, _ in self._measured])
        quat = sd[self._s["imu_quat"]].copy()
        gyro = sd[self._s["imu_gyro"]].copy()
        accel = self._mean_specific_force(packet)
        rng = self._rng
        if o.noise_per_instant:
            rng = np.random.default_rng((o.seed, int(round(d.time / o.timestep_s))))
        if o.orientation_noise_rad > 0.0:
            delta = np.zeros(4)
            mujoco.mju_axisAngle2Quat(
                delta, *_axis_angle(rng.normal(0.0, o.orientation_noise_rad, 3))
            )
            out = np.zeros(4)
            mujoco.mju_mulQuat(out, quat, delta)
            quat = out
        if o.gyro_noise_radps > 0.0:
            gyro = gyro + rng.normal(0.0, o.gyro_noise_radps, 3)
        if o.accel_noise_mps2 > 0.0:
            accel = accel + rng.normal(0.0, o.accel_noise_mps2, 3)
        if o.joint_noise_rad > 0.0:
            q = q + rng.normal(0.0, o.joint_noise_rad, q.size)
        com, com_velocity = self.com()
        return BodyObservation(
            t_s=float(d.time),
            joint_names=self.constants.joint_names,
            joint_positions_rad=q,
            joint_velocities_radps=qd,
            imu_quaternion_wxyz=quat,
            imu_angular_velocity_radps=gyro,
            imu_linear_acceleration_mps2=accel,
            left_sole=self.sole_wrench(0),
            right_sole=self.sole_wrench(1),
            com_position_m=com,
            com_velocity_mps=com_velocity,
            torso_position_m=d.qpos[self._root_qpos][:3].copy(),
            torso_quaternion_wxyz=d.qpos[self._root_qpos][3:].copy(),
            fallen=self.fallen,
        )

    def linear_momentum(self) -> np.ndarray:
        """Linear momentum of the robot (the pendulum excluded) [kg m/s], world."""
        return self.total_mass_kg * self.com()[1]


def _axis_angle(rotation_vector: np.ndarray) -> tuple[np.ndarray, float]:
    angle = float(np.linalg.norm(rotation_vector))
    if angle < 1e-15:
        return np.array([1.0, 0.0, 0.0]), 0.0
    return rotation_vector / angle, angle
