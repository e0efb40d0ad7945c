"""A robot's stated sphere coverage (how far its collision surface may lie outside its spheres)
and the own check, which asks every sphere at least its link's coverage."""
import math
import warnings

import pytest
import torch
import yaml

import torch_gvimp as tg
from torch_gvimp import defaults as tgd
from torch_gvimp.robots import URDFRobot
from torch_gvimp.robots.registry import robots_dir

F64 = torch.float64
PLANAR = robots_dir() / "planar_2link"


def planar(coverage=None):
    return URDFRobot(PLANAR / "planar_2link.urdf", spheres=PLANAR / "spheres.yaml", workspace_dim=2,
                     coverage=coverage)


def sweep_problem(robot):
    """The straight planar arm swept from −1 to +1 rad about its shoulder, past a box whose face is
    at x = 1.08: at mid-sweep the tip sphere (centre x = 1.0, r = 0.05) is 3 cm off the face; at
    the ends the arm is far from it."""
    sdf = tg.SDFGrid.from_boxes(torch.tensor([[1.33, 0.0]]), torch.tensor([[0.5, 0.4]]), origin=(-2, -2),
                                shape=(401, 401), cell_size=0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return tg.Problem(robot, sdf, torch.tensor([-1.0, 0.0], dtype=F64), torch.tensor([1.0, 0.0], dtype=F64),
                          n_states=21, total_time=4.0)


def test_the_own_check_asks_each_sphere_its_links_coverage():
    p = sweep_problem(planar())
    m = p.straight_line()
    base = tgd.own_check(p, m)
    c = float(base.clearance[0])
    assert c == pytest.approx(0.03, abs=2e-3) and bool(base.passed[0])     # no coverage stated: margin 0
    for cov, passes in ((c - 0.002, True), (c + 0.002, False)):
        q = sweep_problem(planar(coverage=cov))
        assert bool(tgd.own_check(q, m).passed[0]) is passes
        # the same on one link: the tip is on link2; link1 (its spheres ≥ 0.5 m nearer the base) is far
        q = sweep_problem(planar(coverage={"link1": 0.0, "link2": cov}))
        assert bool(tgd.own_check(q, m).passed[0]) is passes
    # link1's spheres, 0.5 m from the tip, are more than 0.4 m off the box: a large coverage there is met
    assert bool(tgd.own_check(sweep_problem(planar(coverage={"link1": 0.3, "link2": 0.0})), m).passed[0])
    # the strategy's clearance is the floor: the larger of the two is asked
    q = sweep_problem(planar(coverage=0.0))
    assert bool(tgd.own_check(q, m, clearance=c - 0.002).passed[0])
    assert not bool(tgd.own_check(q, m, clearance=c + 0.002).passed[0])


def test_sphere_margins_is_the_larger_of_the_clearance_and_the_coverage():
    robot = planar(coverage={"link1": 0.001, "link2": 0.02})
    like = torch.zeros(1, dtype=F64)
    got = tgd.sphere_margins(robot, 0.005, like)
    n1 = len(robot.spheres["link1"])
    assert got.shape == (robot.num_spheres,)
    assert torch.equal(got[:n1], torch.full((n1,), 0.005, dtype=F64))
    assert torch.equal(got[n1:], torch.full((robot.num_spheres - n1,), 0.02, dtype=F64))
    assert tgd.sphere_margins(planar(), 0.005, like) == 0.005          # coverage unknown
    assert tgd.sphere_margins(tg.PointRobot(dim=2, radius=0.5), 0.005, like) == 0.005


def test_fitted_spheres_state_their_fit_tolerance_and_given_ones_none(tmp_path):
    assert planar().sphere_coverage is None
    urdf = tmp_path / "bar.urdf"
    urdf.write_text("""<robot name="bar"><link name="base"/>
      <link name="arm"><collision><geometry><box size="0.4 0.05 0.05"/></geometry></collision></link>
      <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>""")
    robot = URDFRobot(urdf, spheres=None, fit_tolerance=0.004)
    assert torch.equal(robot.sphere_coverage, torch.full((robot.num_spheres,), 0.004, dtype=F64))


@pytest.mark.parametrize("coverage,words", [
    ({"link1": 0.01}, ["missing ['link2']", "e.g. coverage: 0.01", "['link1', 'link2']"]),
    ({"link1": 0.01, "link2": 0.01, "link3": 0.0}, ["links without spheres ['link3']"]),
    (-0.001, ["finite metres >= 0"]),
    ({"link1": math.nan, "link2": 0.0}, ["finite metres >= 0", "link1"]),
    ({"link1": "1 cm", "link2": 0.0}, ["finite metres >= 0", "link1"]),
])
def test_bad_coverage_is_refused_with_what_is_wrong(coverage, words):
    with pytest.raises(ValueError) as err:
        planar(coverage=coverage)
    assert all(w in str(err.value) for w in words), str(err.value)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_shipped_arms_state_the_coverage_of_their_file(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = tg.robots.load(name)
    stated = yaml.safe_load((robots_dir() / name / "coverage.yaml").read_text())
    assert set(stated) == set(robot.spheres)
    want = torch.tensor([stated[link] for link in robot.sphere_link_names], dtype=F64)
    assert torch.equal(robot.sphere_coverage, want)
    # other spheres than the shipped ones: the file does not describe them
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        other = tg.robots.load(name, spheres={k: v for k, v in robot.spheres.items()})
    assert other.sphere_coverage is None


def test_a_problem_files_urdf_robot_takes_its_coverage_and_names_a_bad_one():
    from torch_gvimp.config.robots import build_robot
    spec = {"urdf": str(PLANAR / "planar_2link.urdf"), "spheres": str(PLANAR / "spheres.yaml"), "workspace_dim": 2}
    robot = build_robot(dict(spec, coverage={"link1": 0.01, "link2": 0.02}))
    assert sorted(robot.sphere_coverage.unique().tolist()) == [0.01, 0.02]
    assert build_robot(dict(spec)).sphere_coverage is None
    with pytest.raises(ValueError) as err:
        build_robot(dict(spec, coverage={"link2": 0.02}))
    assert str(err.value).startswith("robot: coverage must give every link") and "missing ['link1']" in str(err.value)
