"""MoveIt motion plan requests (torch_gvimp.scenes.moveit_request): the example file, the wrapped
forms, every error case, and the request as a problem file's and the CLI's start and goal."""
import copy
import doctest
import os
import re

import pytest
import yaml

import torch_gvimp.scenes.moveit_request as request_module
from torch_gvimp import problem_file
from torch_gvimp.scenes.moveit_request import load_motion_plan_request, read_motion_plan_request

HERE = os.path.dirname(__file__)
EXAMPLE = os.path.join(HERE, "..", "examples", "moveit_request_panda.yaml")
SCENE = os.path.join(HERE, "..", "examples", "moveit_table_scene.yaml")
ARM = [f"panda_joint{i}" for i in range(1, 8)]
START = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]      # the example file's numbers
GOAL = [0.8, -0.3, 0.0, -2.0, 0.0, 1.9, 0.785]


def example():
    with open(EXAMPLE) as fh:
        return yaml.safe_load(fh)


def test_example_request_gives_start_and_goal_in_the_robots_joint_order():
    r = load_motion_plan_request(EXAMPLE)
    assert r.group_name == "panda_arm" and r.allowed_planning_time == 5.0 and r.notes == ()
    assert r.start["panda_finger_joint1"] == 0.04 and len(r.start) == 9
    assert r.configuration("start", ARM) == (START, [])
    assert r.configuration("goal", ARM) == (GOAL, [])
    assert r.goal_tolerances["panda_joint4"] == (0.001, 0.001)
    # another order of the planned joints reorders the values by name
    assert r.configuration("goal", ARM[::-1])[0] == GOAL[::-1]


def test_wrapped_forms_read_the_same():
    bare = read_motion_plan_request(example())
    for key in ("request", "motion_plan_request"):
        wrapped = read_motion_plan_request({key: example()})
        assert (wrapped.start, wrapped.goal) == (bare.start, bare.goal)


def test_alternative_goals_and_unused_fields_are_noted():
    data = example()
    other = copy.deepcopy(data["goal_constraints"][0])
    other["joint_constraints"][0]["position"] = -0.8
    data["goal_constraints"].append(other)
    data["goal_constraints"][0]["position_constraints"] = [{"link_name": "panda_hand"}]
    data["start_state"]["attached_collision_objects"] = [{"link_name": "panda_hand"}]
    r = read_motion_plan_request(data)
    assert r.goal["panda_joint1"] == 0.8                                   # the first goal
    assert any("2 alternative goals; the first is planned" in n for n in r.notes)
    assert any("only the joint constraints are planned to" in n for n in r.notes)
    assert any("attached_collision_objects are not modelled" in n for n in r.notes)


def test_a_locked_joint_set_otherwise_is_noted_and_stays_locked():
    data = example()
    data["start_state"]["joint_state"]["position"][7] = 0.01
    q, notes = read_motion_plan_request(data).configuration("start", ARM, {"panda_finger_joint1": 0.04})
    assert q == START
    assert notes == ["the request's start sets the locked joint panda_finger_joint1 to 0.01; it stays locked at 0.04 "
                     "(to plan with the request's value, lock it there: --lock panda_finger_joint1=0.01)"]
    assert read_motion_plan_request(example()).configuration("start", ARM, {"panda_finger_joint1": 0.04})[1] == []


def edited(path, value):
    data = example()
    *head, last = path
    node = data
    for k in head:
        node = node[k]
    if value is KeyError:
        del node[last]
    else:
        node[last] = value
    return data


ERRORS = [
    (("start_state",), KeyError, "start state at start_state.joint_state: is missing"),
    (("start_state", "joint_state", "position"), [0.0], "needs lists name and position of the same length, got 9 names "
                                                        "and 1 positions"),
    (("start_state", "joint_state", "position", 2), "x", "start_state.joint_state.position[2]: expected a number"),
    (("start_state", "joint_state", "name", 1), "panda_joint1", "names joint 'panda_joint1' twice"),
    (("goal_constraints",), [], "goal at goal_constraints: is missing or empty"),
    (("goal_constraints", 0, "joint_constraints"), [],
     "goal_constraints[0].joint_constraints: is empty"),
    (("goal_constraints", 0, "joint_constraints", 3, "position"), KeyError,
     "goal_constraints[0].joint_constraints[3].position: is missing"),
    (("goal_constraints", 0, "joint_constraints", 3, "joint_name"), "panda_joint1",
     "constrains joint 'panda_joint1' twice"),
    (("goal_constraints", 0, "joint_constraints", 0, "tolerance"), 0.1,
     "goal_constraints[0].joint_constraints[0]: unknown key(s) ['tolerance']"),
    (("start_sate",), {}, "unknown key(s) ['start_sate']"),
]


@pytest.mark.parametrize("case", range(len(ERRORS)))
def test_error_messages(case):
    path, value, message = ERRORS[case]
    with pytest.raises(ValueError, match=re.escape(message)) as info:
        read_motion_plan_request(edited(path, value))
    assert "Fix:" in str(info.value)


def test_a_pose_goal_asks_for_inverse_kinematics_first():
    data = edited(("goal_constraints", 0, "joint_constraints"), [])
    data["goal_constraints"][0]["position_constraints"] = [{"link_name": "panda_hand"}]
    with pytest.raises(ValueError, match="the goal is given by position_constraints \\(a pose goal\\). Fix: solve "
                                         "inverse kinematics"):
        read_motion_plan_request(data)


def test_a_missing_planned_joint_names_the_joint_and_the_group(tmp_path):
    data = edited(("goal_constraints", 0, "joint_constraints"), example()["goal_constraints"][0]["joint_constraints"][:6])
    r = read_motion_plan_request(data)
    with pytest.raises(ValueError, match=re.escape("goal_constraints[0].joint_constraints has no position for the "
                                                   "planned joint(s) ['panda_joint7']")) as info:
        r.configuration("goal", ARM)
    assert "its group is 'panda_arm'" in str(info.value) and "Fix:" in str(info.value)
    with pytest.raises(FileNotFoundError, match="no motion plan request file"):
        load_motion_plan_request(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("start_state: [1, 2\n")
    with pytest.raises(ValueError, match=re.escape(f"{bad}: not valid YAML")):
        load_motion_plan_request(bad)


def test_docstring_examples():
    result = doctest.testmod(request_module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0 and result.attempted > 0


def test_a_problem_file_takes_its_start_and_goal_from_a_request(tmp_path):
    """``request:`` in a problem file (relative to the file) and ``--request`` give the same problem
    as ``start:`` and ``goal:`` by value; an explicit start wins over the request's; a request with
    a locked joint set otherwise warns; a request for another robot names the joints it lacks."""
    import shutil
    import torch
    for f in (EXAMPLE, SCENE):
        shutil.copy(f, tmp_path)
    plain = tmp_path / "plain.yaml"
    plain.write_text(yaml.safe_dump({"robot": "panda", "scene": "moveit_table_scene.yaml", "start": START, "goal": GOAL}))
    by_request = tmp_path / "request.yaml"
    by_request.write_text(yaml.safe_dump({"robot": "panda", "scene": "moveit_table_scene.yaml",
                                          "request": "moveit_request_panda.yaml"}))
    a, b = problem_file.load(plain, warn=False), problem_file.load(by_request, warn=False)
    assert torch.equal(a.problem.start_state, b.problem.start_state) and torch.equal(a.problem.goal_state, b.problem.goal_state)
    assert b.spec["start"] == START and b.spec["goal"] == GOAL          # a saved result rebuilds without the file
    flag = problem_file.load(None, {"robot": "panda", "scene": str(SCENE), "request": str(EXAMPLE)},
                             {"request": "--request"}, warn=False)
    assert flag.spec["goal"] == GOAL
    mine = [0.1] + START[1:]
    over = problem_file.load(by_request, {"start": mine}, {"start": "--start"}, warn=False)
    assert over.spec["start"] == mine and over.spec["goal"] == GOAL
    data = example()
    data["start_state"]["joint_state"]["position"][7] = 0.02
    (tmp_path / "moveit_request_panda.yaml").write_text(yaml.safe_dump(data))
    noted = problem_file.load(by_request, warn=False)
    assert any("moveit_request_panda.yaml: the request's start sets the locked joint panda_finger_joint1 to 0.02" in w
               for w in noted.warnings)
    with pytest.raises(ValueError, match=re.escape("request: the request's start_state.joint_state has no position for "
                                                   "the planned joint(s) ['x', 'y']")):
        problem_file.load(None, {"robot": "point2d", "scene": "narrow_gap", "request": str(EXAMPLE)}, warn=False)
    with pytest.raises(ValueError, match=re.escape("--request: ")):
        problem_file.load(None, {"robot": "panda", "scene": str(SCENE), "request": str(tmp_path / "nope.yaml")},
                          {"request": "--request"}, warn=False)


def test_the_cli_plans_a_request_and_reports_a_bad_one(tmp_path, capsys):
    from torch_gvimp.cli import main
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(edited(("goal_constraints",), [])))
    rc = main(["plan", "--robot", "panda", "--scene", SCENE, "--request", str(bad), "--quiet"])
    err = capsys.readouterr().err
    assert rc != 0 and "--request: " in err and "goal_constraints: is missing or empty" in err
    assert "Traceback" not in err
