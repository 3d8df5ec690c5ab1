"""nao_sim_node: a simulated NAO body (MuJoCo) behind the interfaces a real NAO has.

Thin over ``ismpc_ros.sim.mujoco_body.MujocoBody`` with NAO's constants (robots/nao/body.py).
The body starts standing in the posture the bridge commands at rest (servos at full stiffness),
settles for ``settle_s`` before sim time 0, then runs on LoLA's command grid t_n = n P
(P = 1 / ``command_rate_hz``, the bridge's grid).

Inputs:

- ``joint_commands`` (sensor_msgs/JointState, the bridge's output): angles by Aldebaran name,
  applied at their stamp. A command that cannot be used (a malformed message, an unknown name,
  a non-finite angle, HipYawPitch pair disagreeing) is refused whole, with an ERROR diagnostic,
  and the previous command is held; angles beyond a joint's range are clamped (WARN). Never
  applied raw.
- ``joint_stiffnesses`` (sensor_msgs/JointState, ``effort`` = stiffness in [0, 1] by name, the
  bridge's): the motors' stiffness from the stamp on (values outside [0, 1] clamped).
- ``external_wrench`` (geometry_msgs/WrenchStamped): force and torque, world axes, at the torso
  point ``wrench_point_m`` (torso frame), from header.stamp on until the next message (the
  semantics of lip_plant_node's).

Outputs, at each grid instant t_n (LoLA's 12 ms cycle): ``joint_states`` (measured positions
and velocities, the 26 Aldebaran names), ``imu`` (sensor_msgs/Imu: torso orientation in the
world, gyro and accelerometer in the IMU frame, seeded noise), ``l_sole_wrench`` and
``r_sole_wrench`` (geometry_msgs/WrenchStamped: the ground's wrench on each sole, frame the
sole, about its origin); the simulator's ground truth on ``ground_truth/``: ``com``
(nav_msgs/Odometry, whole-body CoM position and velocity, world -> com), ``torso``
(geometry_msgs/PoseStamped), ``soles`` (geometry_msgs/PoseArray: l_sole, r_sole), published at
every grid instant and at every control instant t_k = k delta too (a state node then has it
exactly at t_k); ``/clock`` (physics time, at every instant the sim stops at); ``/diagnostics``
(a fall is ERROR, with ``fell``; physics real-time factor, refused and clamped commands).

Lock-step (``real_time_factor: 0``, deterministic): the sim stops at every grid and control
instant; at a grid instant t_n it publishes its outputs and /clock and waits for the joint
command stamped t_n (and, with ``wait_for_stiffness``, the stiffness stamped t_n) before
stepping on; at a control instant it publishes the ground truth and /clock and steps on (the
physics up to the next grid instant depends only on the command already applied). The
command of t_n needs the reference of the t_k <= t_n, which needs com_state(t_k), which the
state node makes from the ground truth of t_k: the sim can never run ahead of the controller,
and every output depends only on the inputs of earlier instants. Paced (``real_time_factor``
> 0): from the first command on (the body stands until the controller has answered t = 0),
one grid period per P / R of wall time on the steady clock, never waiting: the latest command
received is applied at each instant, also one whose instant has passed (counted late, as
LoLA takes whatever command came last); an instant without a new command is counted missed.
While lock-step waits longer than ``resend_period_s`` the outputs of the instant are offered
again (a lost message is answered).

``stamp_clock: wall`` makes the body a robot on the wall clock (``use_sim_time`` false, paced
only): no ``/clock``; each grid instant's outputs are stamped with the PC's ROS time when they
are sent, as nao_lola stamps a real NAO's packets (the ground truth of a control instant
between two grid instants with the offset of the last one); the body runs from the start, not
from the first command; the stamps of joint commands, stiffnesses and external wrenches are
read in that ROS time too, through the offset of the last packet. Physics times
(``duration_s``, the pendulum's release) stay counted from the start.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock as Clock_
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from ismpc_ros.core.errors import IsmpcError
from ismpc_ros.robots.nao.body import nao_body_constants, nao_urdf_path
from ismpc_ros.robots.nao.bridge import DEFAULT_COMMAND_RATE_HZ, BridgeSettings
from ismpc_ros.robots.nao.ik import DEFAULT_COM_HEIGHT_OFFSET_M
from ismpc_ros.sim.body_loop import standing_posture
from ismpc_ros.sim.mujoco_body import BodyError, MujocoBody, Pendulum, SimOptions
from msg_adapters.errors import MessageError
from msg_adapters.sensors import (
    SOLE_FRAMES,
    TORSO_FRAME,
    com_ground_truth_message,
    imu_message,
    joint_state,
    joint_state_to_command,
    joint_state_to_stiffness,
    pose_message,
    sole_wrench_message,
    soles_message,
    wrench_message_to_wrench,
)
from msg_adapters.stamps import checked_time_ns, ns_to_time, seconds_to_ns

from .common import (
    CYCLE_QOS,
    LATCHED_QOS,
    NodeConfigError,
    declare_float_parameter,
    declare_parameter,
    declare_robot_config,
    run,
)
from .health import ERROR, OK, WARN, CycleTimer, NodeHealth

#: the torso point pushes act at by default: the centre of the torso's strike box (body.py)
DEFAULT_WRENCH_POINT_M = (-0.01, 0.0, 0.065)
#: a command held for this marker was refused (the previous command stays)
_REFUSED = None


class NaoSimNode(Node):
    """The MuJoCo NAO: commands in, LoLA's sensors and the ground truth out."""

    def __init__(self) -> None:
        super().__init__("nao_sim_node")
        self.config = declare_robot_config(self)
        f = declare_float_parameter
        constants = nao_body_constants()
        urdf = str(declare_parameter(self, "urdf_path", "", "the body's URDF ('' = package's)"))
        friction = f(self, "friction", 1.0, 0.0, 10.0, "sole-ground friction coefficient")
        self.real_time_factor = f(
            self,
            "real_time_factor",
            1.0,
            0.0,
            100.0,
            "wall-clock pacing (1: real time, never waiting; 0: lock-step with the controller)",
        )
        gyro = f(self, "imu_gyro_noise_radps", 0.0, 0.0, 10.0, "gyro noise std [rad/s]")
        accel = f(self, "imu_accel_noise_mps2", 0.0, 0.0, 100.0, "accelerometer noise std")
        orientation = f(self, "imu_orientation_noise_rad", 0.0, 0.0, 1.0, "orientation noise")
        seed = int(declare_parameter(self, "seed", 0, "seed of the IMU noise", 0, 2**31 - 1))
        joint_noise = f(self, "joint_noise_rad", 0.0, 0.0, 1.0, "joint angle noise std [rad]")
        mass_scale = f(
            self, "mass_scale", 1.0, 0.5, 2.0, "model error: the links' masses scaled by this"
        )
        com_offset = declare_parameter(
            self,
            "com_offset_m",
            [0.0, 0.0, 0.0],
            "model error: the whole-body CoM moved by this, torso frame [m]",
        )
        noise_per_instant = bool(
            declare_parameter(
                self,
                "noise_per_instant",
                False,
                "draw each instant's sensor noise from (seed, instant): the offline loop's noise",
            )
        )
        mass = f(self, "pendulum_mass_kg", 0.0, 0.0, 100.0, "pendulum bob mass (0: none)")
        length = f(self, "pendulum_length_m", 0.5, 0.05, 5.0, "pendulum length [m]")
        angle = f(self, "pendulum_angle_deg", 30.0, 0.1, 90.0, "pendulum release angle [deg]")
        heading = f(
            self,
            "pendulum_direction_deg",
            0.0,
            -360.0,
            360.0,
            "direction of the pendulum's push in the ground plane (0: +x, 90: +y) [deg]",
        )
        release = f(self, "pendulum_time_s", 2.7, 0.0, 1e6, "pendulum release (sim time) [s]")
        duration_s = f(
            self, "duration_s", 0.0, 0.0, 1e6, "simulated time to run [s] (0: until stopped)"
        )
        tilt = f(
            self,
            "fall_tilt_deg",
            math.degrees(constants.fall_tilt_rad),
            1.0,
            90.0,
            "fallen when the torso tilts more than this [deg]",
        )
        height = f(
            self,
            "fall_height_m",
            constants.fall_height_m,
            0.0,
            1.0,
            "fallen when the torso is lower than this [m]",
        )
        self.settle_s = f(self, "settle_s", 0.5, 0.0, 10.0, "standing before sim time 0 [s]")
        rate = f(
            self,
            "command_rate_hz",
            DEFAULT_COMMAND_RATE_HZ,
            1.0,
            1000.0,
            "the output and command grid (the bridge's; LoLA: 83 Hz)",
        )
        offset = f(
            self,
            "com_height_offset_m",
            DEFAULT_COM_HEIGHT_OFFSET_M,
            -0.1,
            0.1,
            "the bridge's CoM height offset (the standing posture) [m]",
        )
        point = declare_parameter(
            self,
            "wrench_point_m",
            list(DEFAULT_WRENCH_POINT_M),
            "where external_wrench acts, in the torso frame [m]",
        )
        self.wait_for_stiffness = bool(
            declare_parameter(
                self,
                "wait_for_stiffness",
                True,
                "lock-step also waits for the stiffness of each command instant",
            )
        )
        self.min_subscribers = int(
            declare_parameter(
                self,
                "min_subscribers",
                0,
                "subscribers of ground_truth/com to wait for before t = 0",
                0,
                100,
            )
        )
        self.min_sensor_subscribers = int(
            declare_parameter(
                self,
                "min_sensor_subscribers",
                0,
                "subscribers of each sensor topic (joint_states, imu, sole wrenches) to wait "
                "for before t = 0 (a state estimator and the recorder: 2)",
                0,
                100,
            )
        )
        self.stamp_clock = str(
            declare_parameter(
                self,
                "stamp_clock",
                "sim",
                "'sim': physics time on /clock and in the stamps; 'wall': a robot's stamps, "
                "the PC's ROS time (paced only, no /clock)",
            )
        )
        resend_period_s = f(
            self,
            "resend_period_s",
            0.2,
            0.001,
            10.0,
            "wall time between offers of the outputs while lock-step waits [s]",
        )
        try:
            self.wrench_point = tuple(float(v) for v in point)
            if len(self.wrench_point) != 3 or not all(map(math.isfinite, self.wrench_point)):
                raise BodyError("wrench_point_m", point, "three finite numbers expected")
            if self.stamp_clock not in ("sim", "wall"):
                raise BodyError("stamp_clock", self.stamp_clock, "'sim' or 'wall' expected")
            if self.stamp_clock == "wall" and self.real_time_factor <= 0.0:
                raise BodyError(
                    "stamp_clock", "wall", "a robot's clock needs pacing (real_time_factor > 0)"
                )
            constants = replace(
                constants, fall_tilt_rad=math.radians(tilt), fall_height_m=float(height)
            )
            options = SimOptions(
                friction=friction,
                gyro_noise_radps=gyro,
                accel_noise_mps2=accel,
                orientation_noise_rad=orientation,
                seed=seed,
                mass_scale=mass_scale,
                com_offset_m=tuple(float(v) for v in com_offset),
                joint_noise_rad=joint_noise,
                noise_per_instant=noise_per_instant,
            )
            pendulum = None
            if mass > 0.0:
                pendulum = Pendulum(
                    mass,
                    length,
                    math.radians(angle),
                    (math.cos(math.radians(heading)), math.sin(math.radians(heading))),
                    release + self.settle_s,
                )
            self.body = MujocoBody(urdf or nao_urdf_path(), constants, options, pendulum)
            bridge = BridgeSettings(command_rate_hz=rate, com_height_offset_m=offset)
            posture, midpoint = standing_posture(self.config, bridge)
        except (IsmpcError, OSError, ValueError) as exc:
            self.get_logger().fatal(f"invalid parameters: {exc}")
            raise NodeConfigError(2) from None
        self.period_ns = bridge.command_period_ns
        self.delta_ns = seconds_to_ns(self.config.sampling_time_s)
        self.duration_ns = seconds_to_ns(duration_s)
        self.body.reset(posture, sole_midpoint_xy_m=midpoint)
        self.body.step_to(self.settle_s)
        self.t_ns = 0
        #: the stamps' ROS time of physics time 0 [ns] (stamp_clock wall; else 0)
        self.stamp_origin_ns = 0
        self.finished = False
        self.started = False
        self.applied_ns = -1  # the grid instant whose command is applied
        self.commands: dict[int, dict[str, float] | None] = {}
        self.stiffnesses: dict[int, dict[str, float]] = {}
        self.refused = self.clamped = self.missed = self.stale = 0
        self.fall_reported = False
        self.health = NodeHealth(self, self.config.sampling_time_s)
        #: physics cost of each grid period (wall, thread CPU) against the period
        self.physics = CycleTimer(self.period_ns * 1e-9)
        #: lock-step: wall time from the outputs of t_n to its command
        self.round_trip = CycleTimer(self.period_ns * 1e-9)
        self.physics_wall_s = 0.0
        self.waiting_since = time.monotonic()
        #: wall time the outputs of each recent grid instant went out, and how long after it
        #: the command of that instant came (the graph's end-to-end latency, both modes)
        self.published_wall: dict[int, float] = {}
        self.latencies_s: list[float] = []
        self.pub_clock = self.create_publisher(Clock, "/clock", CYCLE_QOS)
        self.pub_joints = self.create_publisher(JointState, "joint_states", CYCLE_QOS)
        self.pub_imu = self.create_publisher(Imu, "imu", CYCLE_QOS)
        self.pub_soles = [
            self.create_publisher(WrenchStamped, f"{frame}_wrench", CYCLE_QOS)
            for frame in SOLE_FRAMES
        ]
        self.pub_com = self.create_publisher(Odometry, "ground_truth/com", CYCLE_QOS)
        self.pub_torso = self.create_publisher(PoseStamped, "ground_truth/torso", CYCLE_QOS)
        self.pub_sole_poses = self.create_publisher(PoseArray, "ground_truth/soles", CYCLE_QOS)
        guard = self.health.guard
        self.sub_commands = self.create_subscription(
            JointState, "joint_commands", guard(self.on_command), CYCLE_QOS
        )
        self.create_subscription(
            JointState, "joint_stiffnesses", guard(self.on_stiffness), CYCLE_QOS
        )
        self.create_subscription(
            WrenchStamped, "external_wrench", guard(self.on_wrench), LATCHED_QOS
        )
        steady = Clock_(clock_type=ClockType.STEADY_TIME)
        self.create_timer(resend_period_s, guard(self.on_resend), clock=steady)
        self._pacer = None
        if self.real_time_factor > 0.0:
            self._pacer = self.create_timer(
                self.period_ns * 1e-9 / self.real_time_factor, guard(self.on_pace), clock=steady
            )
        self.get_logger().info(
            f"body {urdf or nao_urdf_path()} ({self.body.total_mass_kg:.3f} kg), grid "
            f"{self.period_ns * 1e-6:.3f} ms, "
            + ("lock-step" if self._pacer is None else f"paced x{self.real_time_factor:g}")
        )
        if self.min_subscribers <= 0:
            self.start()

    # --- inputs ---------------------------------------------------------------------------------
    def on_command(self, msg: JointState) -> None:
        """A joint command: checked now, applied at its stamp (refused ones hold the last)."""
        try:
            stamp, positions = joint_state_to_command(msg)
            stamp -= self.stamp_origin_ns
        except MessageError as exc:
            self.refused += 1
            self.health.reject(self.t_ns * 1e-9, "joint_commands", exc)
            try:  # its instant holds the previous command (lock-step goes on)
                stamp = checked_time_ns(msg.header.stamp, "header.stamp")
            except MessageError:
                return
            stamp -= self.stamp_origin_ns
            if stamp > self.applied_ns:
                self.commands[stamp] = _REFUSED
                self.advance()
            return
        published = self.published_wall.get(stamp)
        if published is not None:
            self.latencies_s.append(time.monotonic() - published)
            del self.latencies_s[:-5000]
        if stamp <= self.applied_ns:
            self.stale += 1  # its instant has passed: paced, it is applied late (a robot's
            if self._pacer is None:  # motor boards take the latest command); lock-step: stale
                return
        try:
            clamped = self.body.check_joint_commands(positions)
        except BodyError as exc:
            self.refused += 1
            self.health.reject(stamp * 1e-9, "joint_commands", exc)
            self.commands[stamp] = _REFUSED
        else:
            if clamped:
                self.clamped += 1
                self.health.publish(
                    stamp * 1e-9,
                    WARN,
                    f"joint commands beyond their limits clamped: {sorted(clamped)}",
                    {"clamped_commands": self.clamped},
                )
            self.commands[stamp] = positions
        self.advance()

    def on_stiffness(self, msg: JointState) -> None:
        """Motor stiffness by name, from the stamp on."""
        try:
            stamp, stiffness = joint_state_to_stiffness(msg)
        except MessageError as exc:
            self.health.reject(self.t_ns * 1e-9, "joint_stiffnesses", exc)
            return
        stamp -= self.stamp_origin_ns
        if stamp > self.applied_ns or self._pacer is not None:
            self.stiffnesses[stamp] = stiffness
            self.advance()

    def on_wrench(self, msg: WrenchStamped) -> None:
        """An external wrench at the torso point from its stamp on, until the next one."""
        try:
            start_ns, force, torque = wrench_message_to_wrench(msg)
            limit = 100.0 * self.body.total_mass_kg * self.config.gravity_mps2
            if not float(np.linalg.norm(force)) <= limit:
                raise BodyError("force", force.tolist(), f"exceeds {limit:.0f} N")
        except IsmpcError as exc:
            self.health.reject(self.t_ns * 1e-9, "external_wrench", exc)
            return
        self.body.set_wrench_from(
            (start_ns - self.stamp_origin_ns) * 1e-9 + self.settle_s,
            tuple(force.tolist()),
            tuple(torque.tolist()),
            self.wrench_point,
        )

    def on_resend(self) -> None:
        """Start once the graph listens; while lock-step waits, offer the outputs again."""
        if self.finished:
            return
        if not self.started:
            commanded = self._pacer is not None or self.sub_commands.get_publisher_count() > 0
            sensors = (self.pub_joints, self.pub_imu, *self.pub_soles)
            listened = self.pub_com.get_subscription_count() >= self.min_subscribers and all(
                p.get_subscription_count() >= self.min_sensor_subscribers for p in sensors
            )
            if commanded and listened:
                self.start()
            return
        if self._pacer is None and time.monotonic() - self.waiting_since > 0.5:
            self.publish_outputs(grid=self.t_ns % self.period_ns == 0, resend=True)

    # --- the loop -------------------------------------------------------------------------------
    def start(self) -> None:
        """Sim time 0: the first outputs."""
        if self.started:
            return
        self.started = True
        self.publish_outputs(grid=True)
        self.advance()

    def next_instant(self, t_ns: int) -> int:
        """The next grid or control instant after t_ns."""
        grid = (t_ns // self.period_ns + 1) * self.period_ns
        control = (t_ns // self.delta_ns + 1) * self.delta_ns
        return min(grid, control)

    def _apply_inputs(self, t_ns: int, lock_step: bool) -> bool:
        """Apply the command (and stiffness) of the grid instant t_ns; False: must wait."""
        if lock_step:
            if t_ns not in self.commands:
                return False
            if self.wait_for_stiffness and t_ns not in self.stiffnesses:
                return False
        for stamp in sorted(s for s in self.stiffnesses if s <= t_ns):
            try:
                self.body.set_stiffness(self.stiffnesses.pop(stamp))
            except BodyError as exc:
                self.health.reject(stamp * 1e-9, "joint_stiffnesses", exc)
        due = sorted(s for s in self.commands if s <= t_ns)
        if not due and not lock_step and t_ns > 0:
            self.missed += 1
        latest = None
        for stamp in due:
            command = self.commands.pop(stamp)
            if command is not _REFUSED:
                latest = command
        if latest is not None:
            self.body.set_joint_commands(latest)  # checked on arrival: clamps only
        self.applied_ns = t_ns
        if lock_step:
            self.round_trip.stop()
        return True

    def advance(self) -> None:
        """Lock-step: step on while the inputs of each grid instant are there."""
        if self._pacer is not None or not self.started:
            return
        while not self.finished:
            on_grid = self.t_ns % self.period_ns == 0
            if on_grid and self.applied_ns < self.t_ns:
                if not self._apply_inputs(self.t_ns, lock_step=True):
                    return
            self.step_to(self.next_instant(self.t_ns))

    def on_pace(self) -> None:
        """Paced: one grid period per wall-clock period, never waiting (once walking).

        The clock starts with the first command (the body stands until the controller has
        answered t = 0, as a robot starts walking when its controller does); from then on
        the body never waits.
        """
        waiting = self.applied_ns < 0 and not self.commands and self.stamp_clock == "sim"
        if not self.started or self.finished or waiting:
            return
        self._apply_inputs(self.t_ns, lock_step=False)
        end = (self.t_ns // self.period_ns + 1) * self.period_ns
        while self.t_ns < end and not self.finished:
            self.step_to(self.next_instant(self.t_ns))

    def step_to(self, t_ns: int) -> None:
        """Integrate to t_ns and publish what is due there."""
        self.physics.start()
        started = time.perf_counter()
        self.body.step_to(self.settle_s + t_ns * 1e-9)
        self.physics_wall_s += time.perf_counter() - started
        self.physics.stop()
        self.t_ns = t_ns
        if self.body.fallen and not self.fall_reported:
            self.fall_reported = True
            when = self.body.fall_time_s - self.settle_s
            self.health.error(
                t_ns * 1e-9,
                f"t = {when:.3f} s: fell ({self.body.fall_reason})",
                self.diagnostic_values() | {"fault": "fall"},
            )
        if self.duration_ns and t_ns >= self.duration_ns:
            self.publish_outputs(grid=t_ns % self.period_ns == 0)
            self.publish_diagnostics()
            self.finished = True
            return
        self.publish_outputs(grid=t_ns % self.period_ns == 0)
        if t_ns % 1_000_000_000 < self.period_ns and t_ns % self.period_ns == 0:
            self.publish_diagnostics()

    # --- outputs --------------------------------------------------------------------------------
    def publish_outputs(self, grid: bool, resend: bool = False) -> None:
        """Ground truth, sensors (grid instants) and /clock of the current instant."""
        if self.stamp_clock == "wall" and grid:
            # stamped when sent, as nao_lola stamps a packet: a body that falls behind the
            # wall clock sends late packets, not packets stamped in the past
            self.stamp_origin_ns = self.get_clock().now().nanoseconds - self.t_ns
        t = self.t_ns + self.stamp_origin_ns  # the stamps
        o = self.body.observe(packet=grid)  # between packets: ground truth, the IMU held
        self.pub_com.publish(com_ground_truth_message(t, o.com_position_m, o.com_velocity_mps))
        self.pub_torso.publish(
            pose_message(t, o.torso_position_m, o.torso_quaternion_wxyz, TORSO_FRAME)
        )
        soles = [self.body.sole_pose(side) for side in (0, 1)]
        self.pub_sole_poses.publish(soles_message(t, [(p, _quaternion_of(r)) for p, r in soles]))
        if grid:
            self.pub_joints.publish(
                joint_state(t, o.joint_names, o.joint_positions_rad, o.joint_velocities_radps)
            )
            opts = self.body.options
            self.pub_imu.publish(
                imu_message(
                    t,
                    o.imu_quaternion_wxyz,
                    o.imu_angular_velocity_radps,
                    o.imu_linear_acceleration_mps2,
                    orientation_variance=opts.orientation_noise_rad**2,
                    gyro_variance=opts.gyro_noise_radps**2,
                    accel_variance=opts.accel_noise_mps2**2,
                )
            )
            for pub, wrench, frame in zip(
                self.pub_soles, (o.left_sole, o.right_sole), SOLE_FRAMES
            ):
                pub.publish(sole_wrench_message(t, wrench.force_n, wrench.torque_nm, frame))
        if self.stamp_clock == "sim":
            clock = Clock()
            clock.clock = ns_to_time(t)
            self.pub_clock.publish(clock)
        if grid and not resend:
            self.published_wall[self.t_ns] = time.monotonic()
            if len(self.published_wall) > 200:
                del self.published_wall[min(self.published_wall)]
            if self._pacer is None:
                self.round_trip.start()
        self.waiting_since = time.monotonic()

    def diagnostic_values(self) -> dict[str, object]:
        """Fall, physics speed, the commands refused, clamped, missed and late."""
        t_s = self.t_ns * 1e-9
        values: dict[str, object] = {
            "fell": self.body.fall_reason if self.body.fallen else "no",
            "physics_real_time_factor": round(t_s / self.physics_wall_s, 2)
            if self.physics_wall_s > 0
            else 0.0,
            "refused_commands": self.refused,
            "clamped_commands": self.clamped,
            "missed_commands": self.missed,
            "late_commands": self.stale,
            "sim_time_s": round(t_s, 6),
        }
        strike = self.body.pendulum_strike
        if "end_s" in strike and self.body.pendulum is not None:
            mass = self.body.pendulum.mass_kg
            values["pendulum_contact_s"] = round(strike["contact_s"] - self.settle_s, 4)
            values["pendulum_bob_speed_mps"] = round(strike["bob_speed_before_mps"], 4)
            values["pendulum_impulse_Ns"] = round(
                mass * (strike["bob_speed_before_mps"] - strike["bob_speed_after_mps"]), 4
            )
        values.update({f"physics_{k}": v for k, v in self.physics.summary().items()})
        values.update({f"latency_{k}": v for k, v in self.round_trip.summary().items()})
        if self.latencies_s:
            ms = np.asarray(self.latencies_s) * 1e3
            values.update(
                {
                    "command_latency_ms_median": round(float(np.median(ms)), 3),
                    "command_latency_ms_p99": round(float(np.percentile(ms, 99)), 3),
                    "command_latency_ms_max": round(float(ms.max()), 3),
                    "commands_later_than_a_period": int((ms > self.period_ns * 1e-6).sum()),
                }
            )
        return values

    def publish_diagnostics(self) -> None:
        """Fallen (ERROR) or walking, with the figures above."""
        if self.body.fallen:
            level, message = ERROR, f"fell ({self.body.fall_reason})"
        else:
            level, message = OK, "standing" if self.t_ns == 0 else "ok"
        self.health.publish(self.t_ns * 1e-9, level, message, self.diagnostic_values())


def _quaternion_of(rotation: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a rotation matrix."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(rotation, dtype=float).reshape(-1))
    return q


def main(args: list[str] | None = None) -> int:
    """Console script ``nao_sim_node``."""
    return run(NaoSimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
