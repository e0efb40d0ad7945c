"""Starts and goals a rounding error outside a joint limit (issue 13 point 6), and --lock parsing."""
import warnings

import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import cli
from torch_gvimp.robots.base import LIMIT_TOLERANCE

START = [-0.8, -1.70, 1.64, 1.29, 1.1, -0.106, 2.2]


@pytest.fixture(scope="module")
def wam():
    return tg.robots.load("wam")


def _sdf():
    return tg.SDFGrid.from_boxes([[5.0, 5.0, 5.0]], [[0.1, 0.1, 0.1]], origin=(-2, -2, -2), shape=(9, 9, 9), cell_size=0.5)


def test_within_the_tolerance_is_clamped_onto_the_limit_with_a_note(wam):
    lo, hi = wam.joint_limits
    goal = torch.tensor(START, dtype=torch.float64)
    goal[0] = lo[0] - 0.5 * LIMIT_TOLERANCE
    goal[6] = hi[6] + 0.9 * LIMIT_TOLERANCE
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        p = tg.Problem(wam, _sdf(), START, goal)
    notes = [str(w.message) for w in caught if "clamped onto the joint limits" in str(w.message)]
    assert len(notes) == 1 and "'wam_j1'" in notes[0] and "'wam_j7'" in notes[0] and notes[0].startswith("goal")
    assert p.goal_state[0, 0].item() == lo[0].item() and p.goal_state[0, 6].item() == hi[6].item()
    assert torch.equal(p.goal_state[0, 1:6], goal[1:6])          # the other joints are untouched
    assert torch.equal(p.goal_state[0, 7:], torch.zeros(7, dtype=torch.float64))


def test_inside_the_limits_gives_no_note(wam):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        p = tg.Problem(wam, _sdf(), START, START)
    assert not [w for w in caught if "clamped" in str(w.message)]
    assert torch.equal(p.start_state[0, :7], torch.tensor(START, dtype=torch.float64))


def test_beyond_the_tolerance_stays_an_error(wam):
    lo, _ = wam.joint_limits
    goal = list(START)
    goal[0] = float(lo[0]) - 2 * LIMIT_TOLERANCE
    with pytest.raises(ValueError, match=r"goal joint 'wam_j1' = -2.6002 is outside its limits \[-2.6, 2.6\].*tolerance"):
        tg.Problem(wam, _sdf(), START, goal)


def test_the_cli_reads_a_goal_clamped_within_the_tolerance(tmp_path, capsys):
    goal = [-2.60005, 0.94, 0, 1.6, 0, -0.919, 1.55]
    rc = cli.main(["plan", "--scene", "wam_desk", "--strategy", "plain", "--iterations", "2", "--seeds", "1", "--quiet",
                   "--start", ",".join(map(str, START)), "--goal", ",".join(map(str, goal)),
                   "--json", str(tmp_path / "s.json")])
    err = capsys.readouterr().err
    assert rc == 0 and "goal: clamped onto the joint limits" in err


@pytest.mark.parametrize("items, expect", [(["a=0.04"], {"a": 0.04}), (["a=1", " b = -2 "], {"a": 1.0, "b": -2.0})])
def test_lock_flags_parse(items, expect):
    assert cli._locks(items) == expect


@pytest.mark.parametrize("bad", ["a", "=1", "a=", "a=x"])
def test_bad_lock_flag_is_one_line_and_exit_2(bad, capsys):
    rc = cli.main(["plan", "--scene", "wam_desk", "--lock", bad])
    err = capsys.readouterr().err
    assert rc == 2 and "--lock: expected JOINT=VALUE" in err and "Traceback" not in err
