"""Read a MoveIt motion plan request (``moveit_msgs/MotionPlanRequest`` as YAML): its start state
and its joint-space goal, e.g. the ``request*.yaml`` files of a MotionBenchMaker problem set.

Supported form (what ``yaml.safe_load`` gives for a request dumped from MoveIt, or written by hand)::

    group_name: panda_arm
    allowed_planning_time: 5.0
    start_state:                      # moveit_msgs/RobotState
      joint_state:                    # sensor_msgs/JointState
        name: [panda_joint1, ..., panda_finger_joint1]
        position: [0.0, ..., 0.04]
    goal_constraints:                 # moveit_msgs/Constraints[], any one of them is a goal
      - joint_constraints:            # moveit_msgs/JointConstraint[]
          - {joint_name: panda_joint1, position: 0.3, tolerance_above: 0.001, tolerance_below: 0.001, weight: 1.0}
          - ...

The request may also be wrapped as ``request:`` (a ``GetMotionPlan`` service request or a
``MoveGroup`` action goal) or ``motion_plan_request:``. Other fields (workspace_parameters,
path_constraints, planner_id, scaling factors, ...) are read past: they do not change what is
planned here.

Conventions (MoveIt's):

- The start state names each joint it sets; joints of other groups (a mobile base, a second
  arm) may be there and are ignored. A ``multi_dof_joint_state`` or ``attached_collision_objects``
  entry is skipped with a note.
- The goal is a joint-space goal: ``joint_constraints`` naming every planned joint. A goal of
  position or orientation constraints only (a pose goal) needs inverse kinematics first and is
  refused. With several ``goal_constraints`` (alternative goals), the first is planned, and a
  note says so. The tolerances are kept in :attr:`MotionPlanRequest.goal_tolerances`; the plan
  ends at ``position`` itself.

Every error is a ``ValueError`` naming the key path and the fix.
"""

from __future__ import annotations

from dataclasses import dataclass

from .moveit import _mapping, _number, _Where, read_yaml_message

__all__ = ["MotionPlanRequest", "read_motion_plan_request", "load_motion_plan_request"]

_REQUEST_KEYS = {"workspace_parameters", "start_state", "goal_constraints", "path_constraints",
                 "trajectory_constraints", "reference_trajectories", "pipeline_id", "planner_id", "group_name",
                 "num_planning_attempts", "allowed_planning_time", "max_velocity_scaling_factor",
                 "max_acceleration_scaling_factor", "cartesian_speed_end_effector_link",
                 "max_cartesian_speed", "cartesian_speed_limited_link"}
_STATE_KEYS = {"joint_state", "multi_dof_joint_state", "attached_collision_objects", "is_diff"}
_JOINT_STATE_KEYS = {"header", "name", "position", "velocity", "effort"}
_CONSTRAINTS_KEYS = {"name", "joint_constraints", "position_constraints", "orientation_constraints",
                     "visibility_constraints"}
_JOINT_CONSTRAINT_KEYS = {"joint_name", "position", "tolerance_above", "tolerance_below", "weight"}


@dataclass(frozen=True)
class MotionPlanRequest:
    """The start and the joint-space goal of a MoveIt motion plan request.

    Attributes:
        start: joint name -> position of ``start_state.joint_state``.
        goal: joint name -> position of the first ``goal_constraints`` entry's joint constraints.
        goal_tolerances: joint name -> (tolerance_below, tolerance_above) of the same constraints.
        group_name: the request's planning group ("" when not given).
        allowed_planning_time: seconds, or None when not given.
        notes: one line per thing that was read but not used.
    """

    start: dict
    goal: dict
    goal_tolerances: dict
    group_name: str
    allowed_planning_time: float | None
    notes: tuple

    def configuration(self, which: str, joint_names, locked: dict | None = None) -> tuple[list, list]:
        """The ``which`` ("start" or "goal") configuration in the order of ``joint_names`` (the
        planned joints), and notes. ``locked``: joint -> the value the robot locks it at; a request
        that sets such a joint to another value gets a note (the lock stays: pass the request's value
        as a lock to plan with it). Raises ValueError when a planned joint is missing."""
        values = self.start if which == "start" else self.goal
        where = "start_state.joint_state" if which == "start" else "goal_constraints[0].joint_constraints"
        missing = [j for j in joint_names if j not in values]
        if missing:
            raise ValueError(f"the request's {where} has no position for the planned joint(s) {missing} (it names "
                             f"{sorted(values) or 'none'}). Fix: give every planned joint of the robot "
                             f"({', '.join(joint_names)}), or check that the request is for this robot"
                             + (f" (its group is {self.group_name!r})" if self.group_name else ""))
        notes = []
        for j, v in (locked or {}).items():
            if j in values and abs(values[j] - v) > 1e-6:
                notes.append(f"the request's {which} sets the locked joint {j} to {values[j]:g}; it stays locked at "
                             f"{v:g} (to plan with the request's value, lock it there: --lock {j}={values[j]:g})")
        return [values[j] for j in joint_names], notes


def _unwrap(data):
    """The MotionPlanRequest mapping inside ``data`` (bare, or under request: / motion_plan_request:)."""
    if isinstance(data, dict):
        for key in ("motion_plan_request", "request"):
            if key in data and isinstance(data[key], dict) and not (set(data) & {"start_state", "goal_constraints"}):
                return data[key], f"{key}."
    return data, ""


def read_motion_plan_request(data) -> MotionPlanRequest:
    """The :class:`MotionPlanRequest` of a parsed ``moveit_msgs/MotionPlanRequest`` mapping (see the
    module docs for the supported form).

    Example:
        >>> r = read_motion_plan_request({
        ...     "start_state": {"joint_state": {"name": ["a", "b"], "position": [0.0, 0.5]}},
        ...     "goal_constraints": [{"joint_constraints": [{"joint_name": "a", "position": 1.0},
        ...                                                 {"joint_name": "b", "position": -0.5}]}]})
        >>> r.configuration("goal", ["b", "a"])
        ([-0.5, 1.0], [])
    """
    data, prefix = _unwrap(data)
    top = _Where(prefix.rstrip(".") or "request", None, "motion plan request")
    if not isinstance(data, dict):
        top.fail("", f"expected a mapping with start_state and goal_constraints, got {data!r:.200}",
                 "give a moveit_msgs/MotionPlanRequest as YAML (see docs/problem-format.md)")
    _mapping(data, top, "", _REQUEST_KEYS, "{start_state: {joint_state: ...}, goal_constraints: [...]}")
    notes = []
    state = data.get("start_state")
    sw = _Where(f"{prefix}start_state", None, "start state")
    if not state or not (state.get("joint_state") if isinstance(state, dict) else None):
        sw.fail("joint_state", "is missing; a request planned here needs its start state (MoveIt would take the "
                "robot's current state, which there is none of here)",
                "give start_state: {joint_state: {name: [...], position: [...]}}, or pass --start")
    _mapping(state, sw, "", _STATE_KEYS, "{joint_state: {name: [...], position: [...]}}")
    multi = state.get("multi_dof_joint_state")
    if isinstance(multi, dict) and multi.get("joint_names"):
        notes.append(f"{prefix}start_state.multi_dof_joint_state is not used (no multi-DOF joints are planned)")
    if state.get("attached_collision_objects"):
        notes.append(f"{prefix}start_state.attached_collision_objects are not modelled (no attached objects)")
    js = _mapping(state["joint_state"], sw, "joint_state", _JOINT_STATE_KEYS, "{name: [...], position: [...]}")
    names, pos = js.get("name") or [], js.get("position") or []
    if not isinstance(names, list) or not isinstance(pos, list) or len(names) != len(pos):
        sw.fail("joint_state", f"needs lists name and position of the same length, got {len(names) if isinstance(names, list) else names!r} "
                f"names and {len(pos) if isinstance(pos, list) else pos!r} positions", "give one position per joint name")
    start = {}
    for i, (n, v) in enumerate(zip(names, pos)):
        if not isinstance(n, str) or not n:
            sw.fail(f"joint_state.name[{i}]", f"expected a joint name, got {n!r}", "give the URDF joint names")
        if n in start:
            sw.fail(f"joint_state.name[{i}]", f"names joint {n!r} twice", "give each joint once")
        start[n] = _number(v, sw, f"joint_state.position[{i}]", "give the joint position (rad or m)")

    goals = data.get("goal_constraints")
    gw = _Where(f"{prefix}goal_constraints", None, "goal")
    if not isinstance(goals, list) or not goals:
        gw.fail("", "is missing or empty; nothing to plan to", "give goal_constraints: [{joint_constraints: [...]}]")
    if len(goals) > 1:
        notes.append(f"{prefix}goal_constraints has {len(goals)} alternative goals; the first is planned")
    g0 = _Where(f"{prefix}goal_constraints[0]", None, "goal")
    first = _mapping(goals[0], g0, "", _CONSTRAINTS_KEYS, "{joint_constraints: [{joint_name: j1, position: 0.5}, ...]}")
    joints = first.get("joint_constraints") or []
    if not joints:
        posed = [k for k in ("position_constraints", "orientation_constraints") if first.get(k)]
        g0.fail("joint_constraints", "is empty" + (f"; the goal is given by {' and '.join(posed)} (a pose goal)"
                                                         if posed else ""),
                "solve inverse kinematics for the goal pose first and give the joint values as joint_constraints")
    if any(first.get(k) for k in ("position_constraints", "orientation_constraints", "visibility_constraints")):
        notes.append(f"{prefix}goal_constraints[0] has pose or visibility constraints besides its joint constraints; "
                     "only the joint constraints are planned to")
    goal, tols = {}, {}
    for i, jc in enumerate(joints):
        key = f"joint_constraints[{i}]"
        _mapping(jc, g0, key, _JOINT_CONSTRAINT_KEYS, "{joint_name: j1, position: 0.5}")
        n = jc.get("joint_name")
        if not isinstance(n, str) or not n:
            g0.fail(f"{key}.joint_name", f"expected a joint name, got {n!r}", "give the URDF joint name")
        if n in goal:
            g0.fail(f"{key}.joint_name", f"constrains joint {n!r} twice", "give each joint once")
        if "position" not in jc:
            g0.fail(f"{key}.position", "is missing", "give the goal position of the joint (rad or m)")
        goal[n] = _number(jc["position"], g0, f"{key}.position", "give the goal position of the joint (rad or m)")
        tols[n] = tuple(_number(jc.get(k, 0.0), g0, f"{key}.{k}", "give the tolerance (rad or m)")
                        for k in ("tolerance_below", "tolerance_above"))
    group = data.get("group_name") or ""
    t = data.get("allowed_planning_time")
    t = None if t in (None, 0, 0.0) else _number(t, top, "allowed_planning_time", "give seconds")
    return MotionPlanRequest(start, goal, tols, str(group), t, tuple(notes))


def load_motion_plan_request(path) -> MotionPlanRequest:
    """:func:`read_motion_plan_request` of a YAML file (errors name the file)."""
    return read_yaml_message(path, "motion plan request", read_motion_plan_request)
