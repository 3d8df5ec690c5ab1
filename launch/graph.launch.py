"""Start the ismpc_ros node graph for a registered robot, with its params file.

    ros2 launch ismpc_ros graph.launch.py robot:=hrp4|nao [sta_enabled:=true|false]
        [use_sim_time:=true|false] [with_plant:=true|false] [with_bridge:=auto|true|false]
        [urdf_path:=FILE] [supervised:=false|true] [realtime_priority:=0..90]

The params file is share/ismpc_ros/params/<robot>.yaml (from ismpc_ros/robots/<robot>/).
with_plant starts the embedded LIP plant too (the closed loop without a robot); with_bridge
starts the robot's bridge node (RobotSpec.bridge_node: nao_bridge_node for NAO, the joint
commands of the walk, with the package's NAO model or urdf_path); ``auto`` (the default) starts
it whenever the robot has one. One launch file serves every robot: what differs lives in the
robot's folder and its registry entry (doc/robots.md).

supervised (false by default: every node configures and activates itself) starts the managed
(lifecycle) nodes of the graph (the bridge, the three controllers, the state estimator; the
LIP plant is a plain node) with ``autostart: false`` and a ``lifecycle_supervisor`` that
configures and activates them (the bridge first, the state source last: it starts the walk)
and, on Ctrl-C, stops the walk (walk_stop, until the footstep plan node stands), then
deactivates them in the reverse order (the state source first, the bridge's stiffness ramp
down last) (doc/lifecycle.md).

realtime_priority (0, off) puts the bridge and the state estimator under SCHED_FIFO at that
priority and the three controllers 10 below it (needs CAP_SYS_NICE or an rtprio limit;
doc/robot_clock.md): on a robot PC shared with other work, what keeps the packets answered.
"""

from __future__ import annotations

#: the controller nodes every robot runs, and the LIP plant that closes the loop without a body
CONTROLLER_NODES = ("footstep_plan_node", "sta_node", "gait_generator_node")
PLANT_NODE = "lip_plant_node"
#: the managed (lifecycle) nodes, in the order a supervisor activates them: the bridge first
#: (it commands from the first reference), then the controllers, the state source last (on the
#: wall clock its timer starts the walk once the controllers listen: they must be active); it
#: stops the walk, then deactivates them in the reverse order (the cycles end at the source,
#: the bridge's stiffness ramp down comes last)
LIFECYCLE_NODES = (
    "nao_bridge_node",
    "footstep_plan_node",
    "sta_node",
    "gait_generator_node",
    "state_estimator_node",
    "ground_truth_state_node",
)
SUPERVISOR = "lifecycle_supervisor"


def graph_nodes(
    robot: str, with_plant: bool, with_bridge: str, with_estimator: str = "auto"
) -> list[str]:
    """The executables the graph starts for a robot (ValueError for a bad switch).

    with_bridge / with_estimator: ``auto`` starts the robot's bridge when it has one, and its
    state estimator when it has one and no plant gives the state; ``true`` / ``false`` force.
    """
    from ismpc_ros.robots import get_robot

    spec = get_robot(robot)
    for name, value in (("with_bridge", with_bridge), ("with_estimator", with_estimator)):
        if value not in ("auto", "true", "false"):
            raise ValueError(f"{name} must be auto, true or false, not {value!r}")
    if with_bridge == "true" and spec.bridge_node is None:
        raise ValueError(f"robot {robot!r} has no bridge node")
    if with_estimator == "true" and spec.state_estimator_node is None:
        raise ValueError(f"robot {robot!r} has no state estimator node")
    nodes = list(CONTROLLER_NODES) + ([PLANT_NODE] if with_plant else [])
    if spec.bridge_node is not None and with_bridge != "false":
        nodes.append(spec.bridge_node)
    estimate = with_estimator == "true" or (with_estimator == "auto" and not with_plant)
    if spec.state_estimator_node is not None and estimate:
        nodes.append(spec.state_estimator_node)
    return nodes


def supervised_nodes(nodes: list[str]) -> list[str]:
    """The graph's managed nodes in activation order (what the supervisor is given)."""
    return [name for name in LIFECYCLE_NODES if name in nodes]


def _launch_nodes(context):
    from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
    from launch_ros.actions import Node
    from launch_ros.substitutions import FindPackageShare

    from ismpc_ros.robots import get_robot

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    robot = arg("robot")
    params = PathJoinSubstitution([FindPackageShare("ismpc_ros"), "params", f"{robot}.yaml"])
    common = [params, {"use_sim_time": arg("use_sim_time").lower() == "true"}]
    bridge = {"urdf_path": arg("urdf_path")}
    if arg("use_sim_time").lower() != "true":
        # a robot's clock: the reference of t_k comes after t_k, on a loaded PC now and then
        # several periods late; the bridge follows the latest one's preview meanwhile
        from ismpc_ros.robots import load_robot
        from ismpc_ros.tools.graph import bridge_extrapolate_s

        bridge["extrapolate_s"] = bridge_extrapolate_s(load_robot(robot).sampling_time_s)
    estimator = {"urdf_path": arg("urdf_path")}
    priority = int(arg("realtime_priority"))
    chain: dict = {}
    if priority > 0:
        bridge["realtime_priority"] = estimator["realtime_priority"] = priority
        chain = {"realtime_priority": max(priority - 10, 1)}
    per_node = {
        "sta_node": [{"sta_enabled": arg("sta_enabled").lower() == "true", **chain}],
        get_robot(robot).bridge_node or "": [bridge],
        get_robot(robot).state_estimator_node or "": [estimator],
    }
    for name in ("footstep_plan_node", "gait_generator_node"):
        if chain:
            per_node[name] = [dict(chain)]
    names = graph_nodes(
        robot,
        arg("with_plant").lower() == "true",
        arg("with_bridge").lower(),
        arg("with_estimator").lower(),
    )
    supervised = arg("supervised").lower()
    if supervised not in ("true", "false"):
        raise ValueError(f"supervised must be true or false, not {supervised!r}")
    managed = supervised_nodes(names) if supervised == "true" else []
    for name in managed:  # Unconfigured at start: the supervisor drives them
        per_node[name] = per_node.get(name, []) + [{"autostart": False}]
    nodes = [
        Node(package="ismpc_ros", executable=name, parameters=common + per_node.get(name, []))
        for name in names
    ]
    if managed:
        nodes.append(Node(package="ismpc_ros", executable=SUPERVISOR, arguments=managed))
    return nodes


def generate_launch_description():
    """The graph's nodes for the robot argument, each with the robot's params file."""
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    from launch import LaunchDescription

    return LaunchDescription(
        [
            DeclareLaunchArgument("robot", default_value="hrp4"),
            DeclareLaunchArgument("sta_enabled", default_value="true"),
            DeclareLaunchArgument("use_sim_time", default_value="true"),
            DeclareLaunchArgument("with_plant", default_value="true"),
            DeclareLaunchArgument("with_bridge", default_value="auto"),
            DeclareLaunchArgument("with_estimator", default_value="auto"),
            DeclareLaunchArgument("urdf_path", default_value=""),
            DeclareLaunchArgument("supervised", default_value="false"),
            DeclareLaunchArgument("realtime_priority", default_value="0"),
            OpaqueFunction(function=_launch_nodes),
        ]
    )
