"""The ROS 2 services and actions we speak, as the messages rosidl makes of them.

rosbags bundles message types only. A service ``pkg/srv/S`` is, to rosidl, the messages
``S_Request``, ``S_Response`` and ``S_Event`` (``service_msgs/ServiceEventInfo info``, the request
and the response as bounded sequences of one), and for REP 2011's hash the service itself is the
message of those three as fields ``request_message``, ``response_message``, ``event_message``.
An action ``pkg/action/A`` is the messages ``A_Goal``, ``A_Result``, ``A_Feedback``,
``A_FeedbackMessage`` (``goal_id`` + ``feedback``), the services ``A_SendGoal`` (``goal_id`` +
``goal`` -> ``accepted`` + ``stamp``) and ``A_GetResult`` (``goal_id`` -> ``int8 status`` +
``result``), and the action itself hashed as the message of fields ``goal``, ``result``,
``feedback``, ``send_goal_service``, ``get_result_service``, ``feedback_message``. An empty
message gets rosidl's ``uint8 structure_needs_at_least_one_member``. The hashes this gives are
checked against rosidl's generated code in tests/test_ros2_actions.py.

Texts as in nav2_msgs 1.3.13 (Jazzy), 1.4.2 (Kilted) and 1.1.20 (Humble) (navigation2's
branches), common_interfaces and rcl_interfaces, comments dropped. Jazzy is the base; where the
others differ, ``DIFFERENCES`` says how.
"""

from __future__ import annotations

EMPTY = "uint8 structure_needs_at_least_one_member\n"

SERVICES = {
    "nav_msgs/srv/GetPlan": ("geometry_msgs/PoseStamped start\ngeometry_msgs/PoseStamped goal\nfloat32 tolerance\n",
                             "nav_msgs/Path plan\n"),
    "nav2_msgs/srv/IsPathValid": ("nav_msgs/Path path\n", "bool is_valid\nint32[] invalid_pose_indices\n"),
    "action_msgs/srv/CancelGoal": (
        "action_msgs/GoalInfo goal_info\n",
        "int8 ERROR_NONE=0\nint8 ERROR_REJECTED=1\nint8 ERROR_UNKNOWN_GOAL_ID=2\nint8 ERROR_GOAL_TERMINATED=3\n"
        "int8 return_code\naction_msgs/GoalInfo[] goals_canceling\n"),
}

PLANNER_CODES = ("uint16 NONE=0\nuint16 UNKNOWN=200\nuint16 INVALID_PLANNER=201\nuint16 TF_ERROR=202\n"
                 "uint16 START_OUTSIDE_MAP=203\nuint16 GOAL_OUTSIDE_MAP=204\nuint16 START_OCCUPIED=205\n"
                 "uint16 GOAL_OCCUPIED=206\nuint16 TIMEOUT=207\nuint16 NO_VALID_PATH=208\n")
THROUGH_POSES_CODES = ("uint16 NONE=0\nuint16 UNKNOWN=300\nuint16 INVALID_PLANNER=301\nuint16 TF_ERROR=302\n"
                       "uint16 START_OUTSIDE_MAP=303\nuint16 GOAL_OUTSIDE_MAP=304\nuint16 START_OCCUPIED=305\n"
                       "uint16 GOAL_OCCUPIED=306\nuint16 TIMEOUT=307\nuint16 NO_VALID_PATH=308\n"
                       "uint16 NO_VIAPOINTS_GIVEN=309\n")
NAVIGATE_FEEDBACK = ("geometry_msgs/PoseStamped current_pose\nbuiltin_interfaces/Duration navigation_time\n"
                     "builtin_interfaces/Duration estimated_time_remaining\nint16 number_of_recoveries\n"
                     "float32 distance_remaining\n")
PLAN_RESULT = "nav_msgs/Path path\nbuiltin_interfaces/Duration planning_time\nuint16 error_code\nstring error_msg\n"

ACTIONS = {
    "nav2_msgs/action/ComputePathToPose": (
        "geometry_msgs/PoseStamped goal\ngeometry_msgs/PoseStamped start\nstring planner_id\nbool use_start\n",
        PLANNER_CODES + PLAN_RESULT, ""),
    "nav2_msgs/action/ComputePathThroughPoses": (
        "geometry_msgs/PoseStamped[] goals\ngeometry_msgs/PoseStamped start\nstring planner_id\nbool use_start\n",
        THROUGH_POSES_CODES + PLAN_RESULT, ""),
    "nav2_msgs/action/NavigateToPose": (
        "geometry_msgs/PoseStamped pose\nstring behavior_tree\n",
        "uint16 NONE=0\nuint16 error_code\nstring error_msg\n",
        NAVIGATE_FEEDBACK),
    "nav2_msgs/action/FollowPath": (
        "nav_msgs/Path path\nstring controller_id\nstring goal_checker_id\nstring progress_checker_id\n",
        "uint16 NONE=0\nuint16 UNKNOWN=100\nuint16 INVALID_CONTROLLER=101\nuint16 TF_ERROR=102\n"
        "uint16 INVALID_PATH=103\nuint16 PATIENCE_EXCEEDED=104\nuint16 FAILED_TO_MAKE_PROGRESS=105\n"
        "uint16 NO_VALID_CONTROL=106\nuint16 CONTROLLER_TIMED_OUT=107\n"
        "std_msgs/Empty result\nuint16 error_code\nstring error_msg\n",
        "float32 distance_to_goal\nfloat32 speed\n"),
}


PLAN_RESULT_HUMBLE = "nav_msgs/Path path\nbuiltin_interfaces/Duration planning_time\n"
DIFFERENCES = {
    "kilted": {
        "services": {"nav2_msgs/srv/IsPathValid": (
            "nav_msgs/Path path\nuint8 max_cost 254\nbool consider_unknown_as_obstacle false\n",
            "bool is_valid\nint32[] invalid_pose_indices\n")},
        "actions": {
            "nav2_msgs/action/ComputePathThroughPoses": (
                "nav_msgs/Goals goals\ngeometry_msgs/PoseStamped start\nstring planner_id\nbool use_start\n",
                THROUGH_POSES_CODES + PLAN_RESULT, ""),
            "nav2_msgs/action/NavigateToPose": (
                "geometry_msgs/PoseStamped pose\nstring behavior_tree\n",
                "uint16 NONE=0\nuint16 UNKNOWN=9000\nuint16 FAILED_TO_LOAD_BEHAVIOR_TREE=9001\nuint16 TF_ERROR=9002\n"
                "uint16 TIMEOUT=9003\nuint16 error_code\nstring error_msg\n",
                NAVIGATE_FEEDBACK)}},
    "humble": {  # no error codes in any result yet
        "services": {},
        "actions": {
            "nav2_msgs/action/ComputePathToPose": (ACTIONS["nav2_msgs/action/ComputePathToPose"][0],
                                                   PLAN_RESULT_HUMBLE, ""),
            "nav2_msgs/action/ComputePathThroughPoses": (ACTIONS["nav2_msgs/action/ComputePathThroughPoses"][0],
                                                         PLAN_RESULT_HUMBLE, ""),
            "nav2_msgs/action/NavigateToPose": (ACTIONS["nav2_msgs/action/NavigateToPose"][0],
                                                "std_msgs/Empty result\n", NAVIGATE_FEEDBACK),
            "nav2_msgs/action/FollowPath": ("nav_msgs/Path path\nstring controller_id\nstring goal_checker_id\n",
                                            "std_msgs/Empty result\n", ACTIONS["nav2_msgs/action/FollowPath"][2])}},
}


def service_messages(name: str, request: str, response: str) -> dict[str, str]:
    """The messages of service ``name`` (``pkg/srv/S`` or an action's ``pkg/action/A_SendGoal``)."""
    return {
        f"{name}_Request": request or EMPTY,
        f"{name}_Response": response or EMPTY,
        f"{name}_Event": f"service_msgs/ServiceEventInfo info\n{name}_Request[<=1] request\n"
                         f"{name}_Response[<=1] response\n",
        name: f"{name}_Request request_message\n{name}_Response response_message\n{name}_Event event_message\n",
    }


def action_messages(name: str, goal: str, result: str, feedback: str) -> dict[str, str]:
    messages = {f"{name}_Goal": goal or EMPTY, f"{name}_Result": result or EMPTY,
                f"{name}_Feedback": feedback or EMPTY,
                f"{name}_FeedbackMessage": f"unique_identifier_msgs/UUID goal_id\n{name}_Feedback feedback\n"}
    messages |= service_messages(f"{name}_SendGoal", f"unique_identifier_msgs/UUID goal_id\n{name}_Goal goal\n",
                                 "bool accepted\nbuiltin_interfaces/Time stamp\n")
    messages |= service_messages(f"{name}_GetResult", "unique_identifier_msgs/UUID goal_id\n",
                                 f"int8 status\n{name}_Result result\n")
    messages[name] = (f"{name}_Goal goal\n{name}_Result result\n{name}_Feedback feedback\n"
                      f"{name}_SendGoal send_goal_service\n{name}_GetResult get_result_service\n"
                      f"{name}_FeedbackMessage feedback_message\n")
    return messages


def all_definitions(distro: str = "jazzy") -> dict[str, str]:
    """Every message definition above as ``distro`` has it, by its ROS name."""
    differences = DIFFERENCES.get(distro, {})
    definitions: dict[str, str] = {}
    for name, (request, response) in (SERVICES | differences.get("services", {})).items():
        definitions |= service_messages(name, request, response)
    for name, parts in (ACTIONS | differences.get("actions", {})).items():
        definitions |= action_messages(name, *parts)
    return definitions
