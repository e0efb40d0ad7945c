"""Self-collision pairs to skip for a shipped arm, as MoveIt's setup assistant finds them, written
as an SRDF of ``<disable_collisions link1 link2 reason="Adjacent|Never|Always"/>``.

    python scripts/compute_skipped_pairs.py              # robots/panda/panda.srdf, robots/ur5/ur5.srdf
    python scripts/compute_skipped_pairs.py ur5 --samples 5000 --margin 0.01

Only the sphere model (the arm's spheres.yaml) and forward kinematics (the URDF) are used:

* Adjacent: two links that carry spheres and are joined in the kinematic tree through links
  without spheres only (e.g. panda_link7 - panda_link8 - panda_hand);
* Never: the closest sphere gap ``min_ij |c_i - c_j| - r_i - r_j`` of the two links stays above
  ``margin`` over ``samples`` configurations drawn uniformly inside the joint limits (seeded);
* Always: the gap is below zero in every sample (they cannot be told apart from touching; skipped
  and reported).

Every moving joint is sampled, fingers included (a mimic joint follows its master).  The FK here is
a small batched one of its own (numpy, from yourdfpy's joint model), so the script does not depend
on which joints a planner locks.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np
import yourdfpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from torch_gvimp.robots.spheres import load_spheres  # noqa: E402

ROBOTS = Path(__file__).resolve().parents[1] / "robots"
ARMS = {"panda": ("panda/panda.urdf", "panda/spheres.yaml", "panda/panda.srdf"),
        "ur5": ("ur5/ur5.urdf", "ur5/spheres.yaml", "ur5/ur5.srdf")}
SAMPLES = 5000
MARGIN = 0.01
SEED = 0


def _rotation(axis: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(B,) angles about a unit axis -> (B, 3, 3) by Rodrigues' formula."""
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, v = np.sin(theta)[:, None, None], (1 - np.cos(theta))[:, None, None]
    return np.eye(3) + s * K + v * (K @ K)


def link_transforms(urdf: yourdfpy.URDF, q: np.ndarray) -> dict[str, np.ndarray]:
    """Every link's (B, 4, 4) transform in the root frame, for (B, n) values of the actuated joints.

    A joint's child frame is ``T_parent @ origin @ motion(q_joint)``; a mimic joint's value is
    ``multiplier * q_master + offset``.
    """
    value = {name: q[:, k] for k, name in enumerate(urdf.actuated_joint_names)}
    B = q.shape[0]
    children = {j.child for j in urdf.robot.joints}
    (root,) = {j.parent for j in urdf.robot.joints} - children
    T = {root: np.broadcast_to(np.eye(4), (B, 4, 4))}
    pending = list(urdf.robot.joints)
    while pending:
        joint = next(j for j in pending if j.parent in T)
        pending.remove(joint)
        origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=np.float64)
        local = np.broadcast_to(origin, (B, 4, 4)).copy()
        if joint.type != "fixed":
            if joint.mimic is not None:
                x = joint.mimic.multiplier * value[joint.mimic.joint] + joint.mimic.offset
            else:
                x = value[joint.name]
            axis = np.asarray(joint.axis, dtype=np.float64)
            axis = axis / np.linalg.norm(axis)
            motion = np.broadcast_to(np.eye(4), (B, 4, 4)).copy()
            if joint.type == "prismatic":
                motion[:, :3, 3] = x[:, None] * axis
            else:
                motion[:, :3, :3] = _rotation(axis, x)
            local = local @ motion
        T[joint.child] = T[joint.parent] @ local
    return T


def adjacent_pairs(urdf: yourdfpy.URDF, carriers: set[str]) -> set[tuple[str, str]]:
    """Pairs of sphere-carrying links joined through links without spheres only."""
    parent = {j.child: j.parent for j in urdf.robot.joints}
    pairs = set()
    for link in carriers:
        up = parent.get(link)
        while up is not None and up not in carriers:
            up = parent.get(up)
        if up is not None:
            pairs.add(tuple(sorted((link, up))))
    return pairs


def skipped_pairs(urdf_path: Path, spheres_path: Path, samples: int = SAMPLES, margin: float = MARGIN,
                  seed: int = SEED) -> tuple[dict[tuple[str, str], str], dict[tuple[str, str], float]]:
    """(pair -> reason for every skipped pair, pair -> smallest sampled gap for every non-adjacent pair)."""
    urdf = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=False, load_meshes=False,
                              load_collision_meshes=False)
    spheres = load_spheres(spheres_path)
    carriers = set(spheres)
    lo = np.array([urdf.joint_map[n].limit.lower for n in urdf.actuated_joint_names])
    hi = np.array([urdf.joint_map[n].limit.upper for n in urdf.actuated_joint_names])
    q = np.random.default_rng(seed).uniform(lo, hi, size=(samples, len(lo)))
    T = link_transforms(urdf, q)
    centres = {link: np.einsum("bij,kj->bki", T[link][:, :3, :3], rows[:, :3]) + T[link][:, None, :3, 3]
               for link, rows in spheres.items()}
    adjacent = adjacent_pairs(urdf, carriers)
    reasons = {pair: "Adjacent" for pair in adjacent}
    gaps = {}
    for a, b in itertools.combinations(sorted(carriers), 2):
        if (a, b) in adjacent:
            continue
        d = np.linalg.norm(centres[a][:, :, None] - centres[b][:, None, :], axis=-1)
        gap = (d - spheres[a][None, :, None, 3] - spheres[b][None, None, :, 3]).min(axis=(1, 2))  # (samples,)
        gaps[(a, b)] = float(gap.min())
        if gap.min() > margin:
            reasons[(a, b)] = "Never"
        elif gap.max() < 0:
            reasons[(a, b)] = "Always"
    return reasons, gaps


def srdf_text(robot: str, reasons: dict[tuple[str, str], str], samples: int, margin: float, seed: int) -> str:
    order = {"Adjacent": 0, "Never": 1, "Always": 2}
    lines = [
        '<?xml version="1.0"?>',
        "<!--",
        f"  Self-collision pairs skipped for the {robot}, written by scripts/compute_skipped_pairs.py from its",
        "  sphere model: Adjacent = joined through links without spheres; Never = sphere gap above",
        f"  {margin} m in all of {samples} uniform random configurations inside the limits (seed {seed},",
        "  fingers included); Always = in contact in all of them.",
        "-->",
        f'<robot name="{robot}">',
    ]
    for (a, b), reason in sorted(reasons.items(), key=lambda kv: (order[kv[1]], kv[0])):
        lines.append(f'  <disable_collisions link1="{a}" link2="{b}" reason="{reason}"/>')
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("arms", nargs="*", metavar="ARM", help=f"arms to do (default: all of {list(ARMS)})")
    parser.add_argument("--samples", type=int, default=SAMPLES)
    parser.add_argument("--margin", type=float, default=MARGIN)
    parser.add_argument("--seed", type=int, default=SEED)
    args = parser.parse_args(argv)
    unknown = [a for a in args.arms if a not in ARMS]
    if unknown:
        parser.error(f"unknown arm(s) {unknown}; known: {list(ARMS)}")
    for arm in args.arms or list(ARMS):
        urdf, spheres, srdf = (ROBOTS / p for p in ARMS[arm])
        reasons, gaps = skipped_pairs(urdf, spheres, args.samples, args.margin, args.seed)
        srdf.write_text(srdf_text(arm, reasons, args.samples, args.margin, args.seed))
        counts = {r: sum(v == r for v in reasons.values()) for r in ("Adjacent", "Never", "Always")}
        checked = len(gaps) - counts["Never"] - counts["Always"]
        print(f"{arm}: {len(reasons)} skipped pairs {counts}, {checked} pairs checked -> {srdf}")
        for pair, reason in reasons.items():
            if reason == "Always":
                print(f"  always in contact: {pair}")


if __name__ == "__main__":
    main()
