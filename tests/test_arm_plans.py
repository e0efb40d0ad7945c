"""End-to-end arm plans on the reference scenes (SPEC §5): the WAM at the desk, the 2-link arm."""
import pytest
import torch

import torch_gvimp as tg


@pytest.fixture(scope="module")
def wam_desk():
    return tg.scenes.load("wam_desk")


def sphere_clearance_at_support_states(problem, mean):
    """Independent check: exact box distances (not the grid) for every sphere of every interior
    support state, minus the radius."""
    from torch_gvimp.sdf import box_signed_distance
    scene_boxes = problem.scene_boxes
    q = mean[:, 1:-1, : problem.dof]
    c = problem.robot.sphere_centers(q)
    d = box_signed_distance(c, *scene_boxes) - problem.robot.sphere_radii(q)
    return d.flatten(1).amin(-1)


@pytest.fixture(scope="module")
def wam_plans(wam_desk):
    out = {}
    for dtype in (torch.float64, torch.float32):
        p = wam_desk.make_problem(0, dtype=dtype)
        p.scene_boxes = tuple(b.to(dtype) for b in wam_desk.boxes)
        out[dtype] = (p, wam_desk.make_planner().solve(p))
    return out


def test_wam_desk_plan_is_collision_free(wam_plans):
    p, r = wam_plans[torch.float64]
    assert r.collision_free.item()
    assert sphere_clearance_at_support_states(p, r.mean).item() >= 0
    c0 = p.state_cost(p.straight_line())["collision"]
    c1 = p.state_cost(r.mean)["collision"]
    assert c1 <= 0.1 * c0                       # collision cost down by ≥ 90 % from the straight line
    # the mean stays inside the WAM's joint limits
    lo, hi = p.robot.joint_limits
    q = r.mean[0, :, :7]
    assert ((q >= lo - 0.05) & (q <= hi + 0.05)).all()


def test_wam_float32_gives_the_same_collision_verdict(wam_plans):
    p32, r32 = wam_plans[torch.float32]
    _, r64 = wam_plans[torch.float64]
    assert r32.mean.dtype == torch.float32
    assert r32.collision_free.item() == r64.collision_free.item()
    assert sphere_clearance_at_support_states(p32, r32.mean.double().float()).item() >= 0


def test_two_link_arm_one_obstacle():
    """The planar-arm defaults (defaults.py: σ_obs 0.002, N 30) plan around the box. SPEC's scene
    settings (σ_obs 0.01) are too soft for this: at T = 10 their exact optimum (closed-form limit
    expectations) sits 3–6 cm inside the box."""
    from torch_gvimp import defaults as tgd
    scene = tg.scenes.load("one_obstacle")
    p = scene.make_problem(0, **tgd.problem_defaults("planar_2link"))
    assert not p.collision_free(p.straight_line()).item()         # the straight line hits the box
    r = tg.GVIPlanner(**tgd.planner_defaults("planar_2link")).solve(p)
    assert r.collision_free.item()
    from torch_gvimp.sdf import box_signed_distance
    q = r.mean[0, 1:-1, :2]
    d = box_signed_distance(p.robot.sphere_centers(q), *scene.boxes) - p.robot.sphere_radii(q)
    assert d.min() >= 0
