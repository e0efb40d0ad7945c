"""Forward-kinematics throughput: torch_gvimp's fused WAM FK against pytorch-kinematics.

For batches of 1e3, 1e4 and 1e5 WAM configurations, in float32 and float64, prints the
configurations per second of

* ``fused spheres``: ``URDFRobot.sphere_centers`` (the 16 sphere centres the planner needs),
* ``fused frames``: ``URDFRobot.link_transforms`` (all 15 link frames as 4x4 matrices),
* ``pk frames``: pytorch-kinematics' ``Chain.forward_kinematics`` (all 15 frames),
* ``fused grad`` / ``pk grad``: forward + backward of the sum of the sphere centres (pk: its
  frames with the sphere offsets applied), as a Jacobian-based solver would use them,

then the sphere-fitting time and sphere count for a mesh arm (capsule, box, cylinder STL meshes
on revolute, prismatic and fixed joints, as in tests/test_robots.py) and for the WAM's URDF
primitives.  Output is a markdown table.

    python scripts/bench_fk.py [--repeats 5] [--threads N]
"""

from __future__ import annotations

import argparse
import copy
import math
import tempfile
import time
from pathlib import Path

import torch
import trimesh

from torch_gvimp.robots import URDFRobot, load
from torch_gvimp.robots.registry import robots_dir


def best_time(fn, repeats: int) -> float:
    fn()  # warm-up (allocations, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def pk_sphere_centres(chain, q, offsets_by_link):
    frames = chain.forward_kinematics(q)
    out = []
    for link, p in offsets_by_link.items():
        M = frames[link].get_matrix()
        out.append(torch.einsum("bij,sj->bsi", M[:, :3, :3], p) + M[:, None, :3, 3])
    return torch.cat(out, 1)


def bench_fk(repeats: int) -> list[str]:
    robot = load("wam")
    rows = ["| dtype | batch | fused spheres | fused frames | pk frames | fused grad | pk grad | speed-up (spheres vs pk frames) |",
            "|---|---|---|---|---|---|---|---|"]
    lo, hi = robot.joint_limits
    for dtype in (torch.float32, torch.float64):
        chain = copy.deepcopy(robot.chain).to(dtype=dtype)
        offsets = {k: torch.tensor(v[:, :3], dtype=dtype) for k, v in robot.spheres.items()}
        for batch in (10**3, 10**4, 10**5):
            gen = torch.Generator().manual_seed(0)
            q = (lo + (hi - lo) * torch.rand(batch, 7, generator=gen, dtype=torch.float64)).to(dtype)
            qg = q.clone().requires_grad_(True)

            def fused_grad():
                qg.grad = None
                robot.sphere_centers(qg).sum().backward()

            def pk_grad():
                qg.grad = None
                pk_sphere_centres(chain, qg, offsets).sum().backward()

            t = {
                "fs": best_time(lambda: robot.sphere_centers(q), repeats),
                "ff": best_time(lambda: robot.link_transforms(q), repeats),
                "pk": best_time(lambda: chain.forward_kinematics(q), repeats),
                "fg": best_time(fused_grad, repeats),
                "pg": best_time(pk_grad, repeats),
            }
            rate = {k: batch / v for k, v in t.items()}
            rows.append(
                f"| {str(dtype).replace('torch.', '')} | {batch:.0e} | {rate['fs']:.3g} | {rate['ff']:.3g} | "
                f"{rate['pk']:.3g} | {rate['fg']:.3g} | {rate['pg']:.3g} | {rate['fs'] / rate['pk']:.1f}x |"
            )
    return rows


def write_mesh_arm(root: Path) -> Path:
    """The mesh arm of tests/test_robots.py: capsule, box, cylinder STL meshes on three links."""
    trimesh.creation.capsule(height=0.3, radius=0.05, count=[16, 16]).export(root / "capsule.stl")
    trimesh.creation.box(extents=(0.3, 0.08, 0.06)).export(root / "box.stl")
    trimesh.creation.cylinder(radius=0.04, height=0.2, sections=24).export(root / "cylinder.stl")
    half_pi = repr(math.pi / 2)
    urdf = f"""<robot name="mesh_arm">
  <link name="base"/>
  <link name="link1"><collision><origin xyz="0.2 0 0" rpy="0 {half_pi} 0"/>
    <geometry><mesh filename="capsule.stl"/></geometry></collision></link>
  <link name="link2"><collision><origin xyz="0.15 0 0.02" rpy="0.3 0 0.1"/>
    <geometry><mesh filename="box.stl"/></geometry></collision></link>
  <link name="link3"><collision><origin xyz="0 0 0.15"/>
    <geometry><mesh filename="cylinder.stl" scale="1 1 1.5"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="link1"/><child link="link2"/><origin xyz="0.4 0 0" rpy="0.2 0.1 0"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.2" effort="1" velocity="1"/></joint>
  <joint name="j3" type="fixed"><parent link="link2"/><child link="link3"/><origin xyz="0.3 0 0" rpy="0 0.5 0"/></joint>
</robot>
"""
    path = root / "mesh_arm.urdf"
    path.write_text(urdf)
    return path


def bench_fitting() -> list[str]:
    rows = ["| robot | links fitted | spheres (per link) | fitting time (s) |", "|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        cases = {
            "mesh test arm (STL capsule, box, cylinder)": write_mesh_arm(Path(tmp)),
            "WAM URDF primitives": robots_dir() / "wam" / "wam.urdf",
        }
        for name, path in cases.items():
            t0 = time.perf_counter()
            robot = URDFRobot(path, spheres=None)
            dt = time.perf_counter() - t0
            per_link = ", ".join(str(len(v)) for v in robot.spheres.values())
            rows.append(f"| {name} | {len(robot.spheres)} | {robot.num_spheres} ({per_link}) | {dt:.2f} |")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per cell (best is reported)")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} CPU threads; configurations per second, "
          f"best of {args.repeats}\n")
    print("\n".join(bench_fk(args.repeats)))
    print()
    print("\n".join(bench_fitting()))


if __name__ == "__main__":
    main()
