"""What the viewer draws, as plain arrays and trimesh objects (no viser here, so it can be tested).

* obstacles: the scene's primitives and meshes, or, for a scene known only by its SDF, the zero
  level set (marching cubes in 3-D, marching squares in 2-D);
* the robot: per-link visual meshes of a URDF (link frame), or its collision spheres;
* the plan's end-effector Gaussian: the position covariance at a support state is propagated
  through the end-effector Jacobian (first order, the same linearisation GPMP2 makes),

      Σ_ee = J(μ_q) Σ_qq Jᵀ(μ_q),   J = ∂p_ee/∂q at the mean,

  and drawn as the ellipsoid {p : (p − p_ee)ᵀ Σ_ee⁻¹ (p − p_ee) ≤ χ²_d(0.997)}, which holds 99.7 %
  of the linearised Gaussian (d = 3, or 2 for planar results).

2-D results live in the plane z = 0 and are seen from above.
"""
from __future__ import annotations

import numpy as np
import torch
import trimesh

__all__ = ["obstacle_meshes", "sdf_contours", "robot_visuals", "end_effector_link", "end_effector_positions",
           "end_effector_covariances", "ellipse", "ellipsoid", "CONFIDENCE"]

CONFIDENCE = 0.997


def _flat_height(sdf) -> float:
    """Thickness given to 2-D obstacles (extruded to slabs z ∈ [−h, 0], so they have a top face to see)."""
    from ..sdf.scene import drawing_grid
    sdf = drawing_grid(sdf)              # a grid-free PrimitiveSDF: its values on a grid over its bounds
    span = float(sdf.cell_size) * (max(sdf.values.shape) - 1)
    return 0.02 * span


def obstacle_meshes(scene, sdf) -> list:
    """The scene's drawable obstacles as world-frame trimeshes; empty when the scene lists none.

    scene: a :class:`~torch_gvimp.problem_file.SceneData` (``obstacles``: box/sphere/mesh dicts) or None.
    sdf: the problem's SDFGrid or PrimitiveSDF (its dimension tells 2-D from 3-D)."""
    out = []
    dim = int(sdf.dim)
    h = _flat_height(sdf) if dim == 2 else 0.0
    for ob in (getattr(scene, "obstacles", None) or []):
        kind = ob.get("type")
        if kind == "box":
            size = np.asarray(ob["size"], dtype=float)
            center = np.asarray(ob["center"], dtype=float)
            rot = np.asarray(ob.get("rotation", np.eye(dim)), dtype=float)
            T = np.eye(4)
            if dim == 2:
                size, center = np.append(size, h), np.append(center, -h / 2)
                T[:2, :2] = rot
            else:
                T[:3, :3] = rot
            T[:3, 3] = center
            out.append(trimesh.creation.box(extents=size, transform=T))
        elif kind == "sphere":
            c = np.asarray(ob["center"], dtype=float)
            m = trimesh.creation.icosphere(subdivisions=3, radius=float(ob["radius"]))
            if dim == 2:
                m.apply_scale([1.0, 1.0, h / (2 * float(ob["radius"]))])
                c = np.append(c, -h / 2)
            m.apply_translation(c)
            out.append(m)
        elif kind in ("cylinder", "capsule", "cone"):
            T = np.eye(4)
            T[:3, :3] = np.asarray(ob["rotation"], dtype=float)
            T[:3, 3] = np.asarray(ob["center"], dtype=float)
            r = float(ob["radius"])
            if kind == "cylinder":
                m = trimesh.creation.cylinder(radius=r, height=float(ob["length"]), sections=32)
            elif kind == "capsule":                # trimesh's capsule: centred, segment length `height`
                m = trimesh.creation.capsule(height=float(ob["length"]), radius=r, count=[32, 32])
            else:                                  # trimesh's cone has its base at z = 0; MoveIt's at −h/2
                m = trimesh.creation.cone(radius=r, height=float(ob["height"]), sections=32)
                m.apply_translation([0.0, 0.0, -0.5 * float(ob["height"])])
            m.apply_transform(T)
            out.append(m)
        elif kind == "mesh":
            out.append(ob["mesh"])
    return out


def sdf_zero_level_set(sdf):
    """A 3-D SDF's zero level set as a world-frame trimesh (marching cubes), or None if the field
    never changes sign."""
    from skimage import measure
    from ..sdf.scene import drawing_grid
    sdf = drawing_grid(sdf)
    v = sdf.values.detach().cpu().double().numpy()
    if not (v.min() < 0 < v.max()):
        return None
    verts, faces, _, _ = measure.marching_cubes(v, level=0.0)
    verts = verts * float(sdf.cell_size) + sdf.origin.detach().cpu().double().numpy()
    # skimage orients faces towards increasing values (outside): keep them facing out of the obstacles
    return trimesh.Trimesh(verts, faces[:, ::-1], process=False)


def sdf_contours(sdf) -> list:
    """A 2-D SDF's zero level set as polylines: list of (P, 2) world points (marching squares)."""
    from skimage import measure
    from ..sdf.scene import drawing_grid
    sdf = drawing_grid(sdf)
    v = sdf.values.detach().cpu().double().numpy()
    origin = sdf.origin.detach().cpu().double().numpy()
    return [c * float(sdf.cell_size) + origin for c in measure.find_contours(v, 0.0)]


def _visual_mesh(geometry, urdf_dir, mesh_dir, link):
    if geometry.box is not None:
        return trimesh.creation.box(extents=np.asarray(geometry.box.size, dtype=float))
    if geometry.cylinder is not None:
        return trimesh.creation.cylinder(radius=float(geometry.cylinder.radius),
                                         height=float(geometry.cylinder.length), sections=24)
    if geometry.sphere is not None:
        return trimesh.creation.icosphere(subdivisions=2, radius=float(geometry.sphere.radius))
    if geometry.mesh is not None:
        from ..robots.urdf import resolve_mesh_path
        path = resolve_mesh_path(geometry.mesh.filename, urdf_dir, mesh_dir, link)
        m = trimesh.load(str(path), force="mesh")
        if geometry.mesh.scale is not None:
            m.apply_scale(np.broadcast_to(np.asarray(geometry.mesh.scale, dtype=float), (3,)))
        return m
    return None


def robot_visuals(robot) -> list:
    """(link, trimesh in the link frame, rgb or None) for every visual of a URDF robot's chain;
    empty for robots without a URDF or whose URDF has no visual geometry."""
    urdf = getattr(robot, "urdf", None)
    if urdf is None:
        return []
    out = []
    chain_links = set(robot.link_names)
    for link in urdf.robot.links:
        if link.name not in chain_links:
            continue
        for vis in link.visuals:
            mesh = _visual_mesh(vis.geometry, robot.urdf_path.parent, robot.mesh_dir, link.name)
            if mesh is None or len(mesh.faces) == 0:
                continue
            if vis.origin is not None:
                mesh = mesh.copy()
                mesh.apply_transform(np.asarray(vis.origin, dtype=float))
            rgb = None
            mat = vis.material
            if mat is not None and mat.color is not None and mat.color.rgba is not None:
                rgb = tuple(int(255 * c) for c in np.asarray(mat.color.rgba)[:3])
            out.append((link.name, mesh, rgb))
    return out


def end_effector_link(robot) -> str | None:
    """The chain's last frame (pytorch-kinematics lists parents before children, so for a serial
    chain it is the tip); None for point robots."""
    names = getattr(robot, "link_names", None)
    return names[-1] if names else None


def end_effector_positions(robot, q: torch.Tensor) -> torch.Tensor:
    """q: (..., n) → (..., 3) end-effector (tip-link origin, or the point) positions, z = 0 in 2-D."""
    tip = end_effector_link(robot)
    if tip is None:                                   # a point robot: the point is q
        p = q[..., : robot.workspace_dim]
    else:
        p = robot.link_transforms(q, [tip])[..., 0, :3, 3]
        if robot.workspace_dim == 2:
            p = p[..., :2]
    if p.shape[-1] == 2:
        p = torch.cat([p, torch.zeros_like(p[..., :1])], -1)
    return p


def end_effector_covariances(robot, mean_q: torch.Tensor, cov_qq: torch.Tensor) -> torch.Tensor:
    """Σ_ee = J Σ_qq Jᵀ at each support state.

    mean_q: (N, n) mean configurations; cov_qq: (N, n, n) their marginal covariances.
    Returns (N, 3, 3) (the z row and column are zero for planar results)."""
    mean_q = mean_q.detach().double()
    J = torch.autograd.functional.jacobian(lambda q: end_effector_positions(robot, q).sum(0), mean_q)  # (3, N, n)
    J = J.permute(1, 0, 2)                                                                        # (N, 3, n)
    return J @ cov_qq.detach().double() @ J.mT


def ellipse(center, cov, confidence: float = CONFIDENCE, points: int = 65) -> np.ndarray:
    """(points, 3) closed outline of the planar {p : (p − c)ᵀ Σ⁻¹ (p − c) ≤ χ²_2(confidence)} (x-y
    block of a (3, 3) or (2, 2) Σ), in the plane z = c_z."""
    from scipy.stats import chi2
    center = np.asarray(center, dtype=float)
    w, V = np.linalg.eigh(0.5 * (cov[:2, :2] + cov[:2, :2].T))
    k = float(np.sqrt(chi2.ppf(confidence, 2)))
    a = np.linspace(0.0, 2 * np.pi, points)
    xy = (np.stack([np.cos(a), np.sin(a)], 1) * (k * np.sqrt(np.clip(w, 0.0, None)))) @ V.T + center[:2]
    return np.concatenate([xy, np.full((points, 1), center[2] if len(center) > 2 else 0.0)], 1)


def ellipsoid(center, cov, dim: int, confidence: float = CONFIDENCE, subdivisions: int = 2):
    """(vertices (V, 3), faces (F, 3)) of {p : (p − c)ᵀ Σ⁻¹ (p − c) ≤ χ²_dim(confidence)}; for dim = 2
    a flat disc (z extent 0.5 % of the largest axis) in the plane of c."""
    from scipy.stats import chi2
    center = np.asarray(center, dtype=float)
    cov = np.asarray(cov, dtype=float)
    k = float(np.sqrt(chi2.ppf(confidence, dim)))
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    axes = k * np.sqrt(np.clip(w, 0.0, None))
    if dim == 2:
        axes[np.argmax(np.abs(V[2]))] = 0.005 * max(axes.max(), 1e-9)
    axes = np.maximum(axes, 1e-6)
    unit = trimesh.creation.icosphere(subdivisions=subdivisions)
    verts = (unit.vertices * axes) @ V.T + center
    return verts, np.asarray(unit.faces)
