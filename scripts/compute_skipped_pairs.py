"""Self-collision pairs to skip for the shipped arms, as MoveIt's setup assistant finds them, written
as SRDFs of ``<disable_collisions link1 link2 reason="Adjacent|Never|Always"/>``.

    python scripts/compute_skipped_pairs.py              # robots/panda/panda.srdf, robots/ur5/ur5.srdf
    python scripts/compute_skipped_pairs.py ur5

Only the sphere model (the arm's spheres.yaml) and forward kinematics are used, through
:func:`torch_gvimp.robots.self_pairs.compute_pairs` with its defaults (adjacent links; "Never":
spheres at least ε_self = 3 cm apart in all of 4000 seeded random configurations inside the
limits; "Always": overlapping in 95 % of them).  The arm is loaded with every moving joint free,
the Panda's finger included, so the skipped set holds whatever a planner later locks.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from torch_gvimp.robots import URDFRobot  # noqa: E402
from torch_gvimp.robots.registry import robots_dir  # noqa: E402
from torch_gvimp.robots.self_pairs import SelfPairs, compute_pairs, save_srdf  # noqa: E402

ARMS = ("panda", "ur5")


def all_joints_free(arm: str) -> URDFRobot:
    """The shipped arm with every moving joint a planning joint (no locked joints)."""
    folder = robots_dir() / arm
    return URDFRobot(folder / f"{arm}.urdf", spheres=folder / "spheres.yaml")


def skipped_pairs(arm: str) -> SelfPairs:
    return compute_pairs(all_joints_free(arm))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("arms", nargs="*", metavar="ARM", help=f"arms to do (default: all of {list(ARMS)})")
    args = parser.parse_args(argv)
    unknown = [a for a in args.arms if a not in ARMS]
    if unknown:
        parser.error(f"unknown arm(s) {unknown}; known: {list(ARMS)}")
    for arm in args.arms or ARMS:
        pairs = skipped_pairs(arm)
        path = save_srdf(robots_dir() / arm / f"{arm}.srdf", pairs, robot_name=arm)
        reasons = [reason for _, _, reason in pairs.disabled]
        counts = {r: reasons.count(r) for r in ("Adjacent", "Never", "Always")}
        print(f"{arm}: {len(pairs.disabled)} skipped link pairs {counts}, {len(pairs.link_pairs)} checked, "
              f"{pairs.num_pairs} sphere pairs -> {path}")


if __name__ == "__main__":
    main()
