"""URDF arms: yourdfpy for the model, pytorch-kinematics for the chain, trimesh for the geometry, a fused FK.

yourdfpy parses the URDF (origins in float64, the specification's default axis x).  From its
joints :class:`URDFRobot` derives the planning group (the moving joints on ``base_link ->
end_link``), the locked joints (every other moving joint, at a constant) and the mimic joints
(``theta = multiplier * theta_master + offset``), and builds a pytorch-kinematics (pk) chain of the
*whole* tree rooted at ``base_link``, in float64: locked joints become fixed joints at their value,
the joints between the URDF's root and ``base_link`` are reversed, and the chain's joint
parameters are the planning joints and the mimics that follow them (:meth:`URDFRobot.chain_q`).

pk's generic forward pass builds a 4x4 transform for every frame and is the bottleneck when a
planner evaluates 10^4-10^5 configurations per iteration, so :class:`URDFRobot` evaluates the same
chain fused for the sphere model (:class:`_FusedFK`): fixed joints are folded into constants, each
moving joint's local rotation is an affine function of ``(sin theta, 1 - cos theta)`` with
constant 3x3 coefficients, and only the frames that carry spheres (and their ancestors) are
composed.  Tests hold it equal to pk's FK and to yourdfpy's to 1e-10 in float64.

The chain is built from yourdfpy's joints rather than by pk's own URDF parser, which rounds joint
origins to float32 (limiting any float64 FK to ~1e-7), defaults a missing ``<axis>`` to z (the
specification says x), and knows nothing of mimic joints (it would give a mimic its own coordinate).
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pytorch_kinematics as pk
import torch
import torch.autograd.forward_ad as fwAD
import trimesh
import yourdfpy

from ..linalg import fastcpu
from . import spheres as sph
from .base import Robot

_SUPPORTED_JOINTS = ("revolute", "continuous", "prismatic", "fixed")


class URDFRobot(Robot):
    """A URDF arm with collision spheres attached to its links.

    The planning group and the collision model are two things:

    * the **planning joints** (``joint_names``, the coordinates of ``q``) are the moving joints on
      the path ``base_link -> end_link`` (without ``end_link``: every moving joint below
      ``base_link``, except the wheels of a mobile base, see below);
    * the **collision model** is the whole URDF tree: every other moving joint is *locked* at a
      constant (``locked_joints``, else 0 clamped into its limits), and every link that carries
      spheres collides, the hand and fingers past ``end_link`` and the parts rigidly attached off
      the chain (a torso column, a head, a camera bracket) included.

    A mimic joint follows its master, ``theta_mimic = multiplier * theta_master + offset`` (URDF
    defaults 1 and 0), in the FK, the sphere centres and the limits: a planning joint's limits are
    intersected with ``(limits_mimic - offset) / multiplier`` of every joint that follows it, and
    the gradient of a mimic's motion flows to its master.  A mimic whose master is locked is locked
    at ``multiplier * value + offset``.  A ``<mimic>`` tag and the ``<axis>`` of a fixed joint are
    ignored (a zero axis there is harmless).

    Without ``end_link``, continuous joints whose child link is named like a wheel or a caster
    (``wheel``, ``caster`` in the name) are locked, not planned: a joint-space planner cannot
    drive a mobile base.  Whenever joints are locked, a one-line :class:`UserWarning` lists them,
    so that a user sees why ``dof`` is 7 and not 9.

    Args:
        urdf_path: the URDF file.
        spheres: a YAML sphere file (``link: [[x, y, z, r], ...]``, offsets in the link frame), a
            dict of the same form, or None to fit spheres to the collision geometry of every link
            of the tree (:func:`torch_gvimp.robots.spheres.fit_spheres`).
        mesh_dir: folder against which ``package://pkg/...`` and relative mesh paths are resolved
            first (tried as ``mesh_dir/pkg/...`` then ``mesh_dir/...``), before the URDF's folder.
        base_link: the frame of the FK and of the sphere centres (default: the URDF's root link).
            Joints above it are locked; the links above it stay in the collision model.
        end_link: the end of the planning chain (default: none, every moving joint plans).
        locked_joints: ``{joint name: value}`` for moving joints that are not planning joints
            (rad or m, within the joint's limits).  Joints not named are locked at 0 clamped into
            their limits.
        workspace_dim: 3, or 2 for planar arms (centres projected to the x-y plane: z dropped).
        fit_tolerance: fitting only: surface points may lie this far (m) outside the spheres.
        max_spheres_per_link: fitting only: at most this many spheres per link.
        exact_links: links fixed to ``base_link`` (on its rigid body) whose URDF collision
            elements are boxes, cylinders or spheres, to be checked for self-collision by those
            exact primitives instead of their spheres (:attr:`exact_links`). A thin base plate is
            what spheres cover worst (the UR5's: 2.4 cm thick, 14.8 cm wide); it never moves, so
            its exact distance is one evaluation per sphere. Its spheres still meet the scene.
        coverage: how far (m) each link's collision surface may lie outside its spheres: one
            value for every link, or ``{link: metres}`` for every link with spheres; default
            ``fit_tolerance`` for fitted spheres, unknown (None) for given ones. The own check
            asks each sphere at least its coverage (:func:`torch_gvimp.defaults.sphere_margins`),
            so that a plan it passes is clear on the geometry, not only on the spheres.
            ``tg.robots.load`` reads it from the robot folder's ``coverage.yaml``.

    Attributes:
        chain: the pk chain (float64) of the whole tree rooted at ``base_link``, with locked joints
            made fixed; its joint parameters are the planning joints and the mimic joints that
            follow them (``chain.get_joint_parameter_names()``, values from :meth:`chain_q`).
        link_names: every link of the tree (pk frame order, ``base_link`` first).
        link_parent: link -> its parent link in the URDF (the URDF's root -> None), the whole tree.
        locked_joints: joint -> the value it is locked at (independent joints only; mimic joints
            of locked joints follow them).  ``URDFRobot(path, locked_joints=r.locked_joints, ...)``
            rebuilds the same robot.
        mimic_joints: mimic joint -> ``(master, multiplier, offset)`` as in the URDF.
        link_body: link -> the index of its rigid body: links with the same index never move with
            respect to each other (they are joined by fixed or locked joints); 0 is the body of
            ``base_link``.
        spheres: dict link -> (k, 4) float64 rows ``[x, y, z, r]`` in that link's frame; its order
            is the sphere order of :meth:`sphere_centers`.
        sphere_link_names: (S,) the link of every sphere.
        sphere_link_index: (S,) int64 tensor, the index in ``link_names`` of every sphere's link.
        sphere_coverage: (S,) float64 tensor, the ``coverage`` of every sphere's link, or None.
        sphere_file: the sphere file given (None for fitted spheres or a dict); the skipped
            self-collision pairs are read from its sibling ``.srdf`` when there is one.
        exact_links: link -> :class:`~torch_gvimp.sdf.PrimitiveSDF` of its collision elements in
            the base frame, for the links named by the ``exact_links`` argument (else empty): the
            self-collision factor measures the other links' spheres against it
            (:class:`~torch_gvimp.factors.SelfCollisionFactor`).

    Joints may be revolute, continuous (limits ``±inf``), prismatic or fixed, and may mimic
    another; floating and planar joints raise a ValueError naming the joint.

    Example:
        >>> import torch, torch_gvimp as tg
        >>> robot = tg.robots.load("wam")
        >>> robot.sphere_centers(torch.zeros(5, 7, dtype=torch.float64)).shape
        torch.Size([5, 16, 3])
    """

    def __init__(
        self,
        urdf_path: str | Path,
        spheres: str | Path | Mapping[str, object] | None = None,
        mesh_dir: str | Path | None = None,
        base_link: str | None = None,
        end_link: str | None = None,
        workspace_dim: int = 3,
        fit_tolerance: float = 0.005,
        max_spheres_per_link: int = 12,
        locked_joints: Mapping[str, float] | None = None,
        exact_links: Sequence[str] = (),
        coverage: float | Mapping[str, float] | None = None,
    ):
        if workspace_dim not in (2, 3):
            raise ValueError(f"workspace_dim must be 2 or 3, got {workspace_dim!r}")
        if spheres is None and not (fit_tolerance >= 0 and max_spheres_per_link >= 1):
            raise ValueError(
                f"fit_tolerance must be >= 0 and max_spheres_per_link >= 1, got {fit_tolerance!r}, "
                f"{max_spheres_per_link!r}"
            )
        if locked_joints is not None and not isinstance(locked_joints, Mapping):
            raise ValueError(
                f"locked_joints must be a mapping joint name -> value, got {type(locked_joints).__name__}"
            )
        path = Path(urdf_path).expanduser().resolve()
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        self.urdf_path = path
        self.mesh_dir = None if mesh_dir is None else Path(mesh_dir).expanduser().resolve()
        data = path.read_bytes()
        try:
            root = ET.fromstring(data)
        except ET.ParseError as err:
            raise ValueError(f"URDF file {path} is not valid XML: {err}") from None
        if root.tag != "robot":
            raise ValueError(f"URDF file {path}: root element is <{root.tag}>, expected <robot>")
        try:
            self.urdf = yourdfpy.URDF.load(
                str(path), build_scene_graph=False, build_collision_scene_graph=False,
                load_meshes=False, load_collision_meshes=False,
            )
        except Exception as err:  # yourdfpy raises bare KeyError/ValueError/TypeError on bad URDFs
            raise ValueError(f"URDF file {path} could not be parsed: {type(err).__name__}: {err}") from None
        self._check_model(base_link, end_link)

        joints = _parse_joints(self.urdf)
        by_child = {j.child: j for j in joints.values()}
        root_link = next(iter({j.parent for j in joints.values()} - set(by_child)))
        self.link_parent: dict[str, str | None] = {root_link: None}
        self.link_parent.update({j.child: j.parent for j in joints.values()})
        base = root_link if base_link is None else base_link
        planning = self._planning_joints(joints, by_child, base, end_link)
        if not planning:
            where = f"on the chain {base} -> {end_link}" if end_link else f"below {base}"
            raise ValueError(
                f"{path.name}: no moving joint {where} to plan with (mimic joints follow others, "
                "wheels are locked); choose base_link/end_link around the joints to plan"
            )
        values = self._locked_values(joints, planning, dict(locked_joints or {}), base, end_link)
        self.locked_joints: dict[str, float] = values
        self.mimic_joints: dict[str, tuple[str, float, float]] = {
            j.name: j.mimic for j in joints.values() if j.mimic is not None
        }
        coords = _coordinates(joints, planning, values)

        self.chain = _build_chain(joints, coords, by_child, base, path)
        self.link_names: list[str] = [self.chain.idx_to_frame[i] for i in range(len(self.chain.idx_to_frame))]
        chain_joints = list(self.chain.get_joint_parameter_names())
        joint_names = [name for name in chain_joints if name in planning]
        # chain joint c takes the value multiplier_c * q[master_c] + offset_c.
        master = [joint_names.index(coords[c][0]) for c in chain_joints]
        self._chain_map = (
            torch.tensor(master, dtype=torch.int64),
            torch.tensor([coords[c][1] for c in chain_joints], dtype=torch.float64),
            torch.tensor([coords[c][2] for c in chain_joints], dtype=torch.float64),
        )
        lower, upper = _planning_limits(joints, coords, joint_names, path)

        if spheres is None:
            sphere_set = self.fit_spheres(fit_tolerance, max_spheres_per_link)
            source = "fitted spheres"
        elif isinstance(spheres, Mapping):
            sphere_set = sph.validate_spheres(spheres)
            source = "spheres argument"
        else:
            sphere_set = sph.load_spheres(spheres)
            source = f"sphere file {Path(spheres)}"
        unknown = [name for name in sphere_set if name not in self.link_names]
        if unknown:
            raise ValueError(
                f"{source} names link(s) {unknown} that are not in the tree of {path.name}; "
                f"its links are: {self.link_names}"
            )
        sphere_set = {k: v for k, v in sphere_set.items() if len(v)}
        if not sphere_set:
            raise ValueError(
                f"{source}: no collision spheres for {path} (no link of the tree has collision "
                "geometry or sphere rows); pass spheres="
            )
        self.spheres: dict[str, np.ndarray] = sphere_set
        self.sphere_coverage = _coverage(coverage if coverage is not None or spheres is not None
                                         else fit_tolerance, sphere_set, source)
        # where the spheres came from: its sibling .srdf holds the skipped self-collision pairs
        self.sphere_file = None if spheres is None or isinstance(spheres, Mapping) else Path(spheres)
        self.sphere_link_names: list[str] = [k for k, v in sphere_set.items() for _ in range(len(v))]
        self.sphere_link_index = torch.tensor(
            [self.link_names.index(k) for k in self.sphere_link_names], dtype=torch.int64
        )
        radii = np.concatenate([v[:, 3] for v in sphere_set.values()])
        limits = (torch.tensor(lower, dtype=torch.float64), torch.tensor(upper, dtype=torch.float64))
        super().__init__(radii=radii, joint_names=joint_names, workspace_dim=workspace_dim, joint_limits=limits)

        frames = _frames_from_chain(self.chain, chain_joints, self._chain_map)
        offsets = np.concatenate([v[:, :3] for v in sphere_set.values()])
        self._sphere_fk = _FusedFK(frames, self.sphere_link_names, offsets)
        self._link_fk = _FusedFK(frames, self.link_names, None)
        self.link_body: dict[str, int] = dict(zip(self.link_names, self._link_fk.body_of_target))
        self.exact_links: dict[str, PrimitiveSDF] = self._exact_link_fields(exact_links)
        if values:
            shown = ", ".join(f"{k}={v:.6g}" for k, v in list(values.items())[:8])
            more = f" and {len(values) - 8} more" if len(values) > 8 else ""
            followers = sorted(m for m in self.mimic_joints if coords[m][0] is None)
            tail = f" (mimic joints {followers} follow them)" if followers else ""
            warnings.warn(
                f"{path.name}: {self.dof} planning joints {joint_names}; locked {len(values)} joint(s) "
                f"off the chain {shown}{more}{tail}; change them with locked_joints={{name: value}}",
                stacklevel=2,
            )

    # ------------------------------------------------------------------ kinematics
    def sphere_centers(self, q: torch.Tensor) -> torch.Tensor:
        """Sphere centres in the base frame, ``c_j(q) = T_{link(j)}(q) [x_j, y_j, z_j, 1]^T``.

        Args:
            q: (..., n) joint values (order ``joint_names``).

        Returns:
            (..., S, d) centres in q's dtype/device (d = workspace_dim: z dropped when 2).
        """
        q = self._check_q(q)
        return self._sphere_fk.points(q, dims=self.workspace_dim)

    def compiled_sphere_jacobian(self, q: torch.Tensor):
        """(centres (M, S, d), ∂c/∂q (M, S, d, n)) at q (M, n) by the compiled FK kernel, in one
        pass; None where the kernel cannot run (see :meth:`_FusedFK.compiled_points`), and then
        :func:`torch_gvimp.factors.obstacle.sphere_centers_jacobian` uses forward-mode autograd."""
        q = self._check_q(q)
        return self._sphere_fk.compiled_points(q, dims=self.workspace_dim, jacobian=True)

    def link_transforms(self, q: torch.Tensor, links: Sequence[str] | None = None) -> torch.Tensor:
        """Homogeneous transforms of link frames in the base frame (for plotting and checks).

        Args:
            q: (..., n) joint values.
            links: names to return (default ``link_names``).

        Returns:
            (..., L, 4, 4) transforms, in the order of ``links``.
        """
        q = self._check_q(q)
        T = self._link_fk.transforms(q)
        if links is None:
            return T
        missing = [name for name in links if name not in self.link_names]
        if missing:
            raise ValueError(f"unknown link(s) {missing}; the tree's links are {self.link_names}")
        idx = torch.tensor([self.link_names.index(name) for name in links], device=T.device)
        return T.index_select(-3, idx)

    def chain_q(self, q: torch.Tensor) -> torch.Tensor:
        """The values of the pk chain's joint parameters: planning joints and their mimics.

        ``theta_c = multiplier_c * q[master_c] + offset_c`` (1 and 0 for a planning joint itself),
        in the order of ``chain.get_joint_parameter_names()``; ``chain.forward_kinematics(
        robot.chain_q(q))`` is pk's FK of this robot.

        Args:
            q: (..., n) planning joint values.

        Returns:
            (..., m) chain joint values in q's dtype/device, differentiable in q.
        """
        q = self._check_q(q)
        idx, mult, off = (t.to(q.device) for t in self._chain_map)
        return q.index_select(-1, idx) * mult.to(q.dtype) + off.to(q.dtype)

    # ------------------------------------------------------------------ geometry
    def collision_parts(self, link: str) -> list[sph.GeometryPart]:
        """The collision elements of ``link`` in its frame (meshes loaded with trimesh)."""
        parts = []
        for col in self.urdf.link_map[link].collisions:
            g, origin = col.geometry, col.origin
            if g is None:
                continue
            if g.box is not None:
                parts.append(sph.box_part(g.box.size, origin))
            elif g.cylinder is not None:
                parts.append(sph.cylinder_part(g.cylinder.radius, g.cylinder.length, origin))
            elif g.sphere is not None:
                parts.append(sph.sphere_part(g.sphere.radius, origin))
            elif g.mesh is not None:
                file = resolve_mesh_path(g.mesh.filename, self.urdf_path.parent, self.mesh_dir, link)
                try:
                    mesh = trimesh.load(str(file), force="mesh")
                except Exception as err:
                    raise ValueError(f"mesh {file} of link '{link}' could not be loaded: {err}") from None
                if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
                    raise ValueError(f"mesh {file} of link '{link}' has no triangles")
                parts.append(sph.mesh_part(mesh, origin, g.mesh.scale))
        return parts

    def collision_meshes(self) -> dict[str, trimesh.Trimesh]:
        """link -> its collision geometry as one mesh in the link frame (links without geometry left out)."""
        out = {}
        for link in self.link_names:
            parts = self.collision_parts(link)
            if parts:
                out[link] = trimesh.util.concatenate([p.mesh for p in parts])
        return out

    def fit_spheres(self, tolerance: float = 0.005, max_spheres_per_link: int = 12) -> dict[str, np.ndarray]:
        """Fit covering spheres to every link of the tree that has collision geometry (``link_names`` order)."""
        fitted = {}
        for link in self.link_names:
            parts = self.collision_parts(link)
            if parts:
                fitted[link] = sph.fit_spheres(parts, tolerance=tolerance, max_spheres=max_spheres_per_link)
        return fitted

    def save_spheres(self, path: str | Path) -> Path:
        """Write this robot's spheres as a YAML sphere file (round-trips exactly)."""
        return sph.save_spheres(path, self.spheres, header=f"collision spheres for {self.urdf_path.name}")

    def _exact_link_fields(self, names) -> dict[str, "PrimitiveSDF"]:
        """link -> PrimitiveSDF of its collision elements in the base frame (see ``exact_links``)."""
        from ..sdf.primitives import Box, Cylinder, PrimitiveSDF, Sphere

        names = [names] if isinstance(names, str) else list(names or ())
        if not names:
            return {}
        where = f"exact_links of {self.urdf_path.name}"
        if self.workspace_dim != 3:
            raise ValueError(f"{where}: exact links need a 3-D workspace (workspace_dim=3)")
        unknown = [n for n in names if n not in self.link_names]
        if unknown:
            raise ValueError(f"{where}: unknown link(s) {unknown}; the tree's links are {self.link_names}")
        base = self.link_names[0]
        T = self.link_transforms(torch.zeros(1, self.dof, dtype=torch.float64), names)[0].numpy()
        out = {}
        for link in dict.fromkeys(names):
            if self.link_body[link] != 0:
                raise ValueError(f"{where}: link '{link}' moves with the planning joints; only links fixed to "
                                 f"'{base}' can be checked by their exact primitives")
            prims = []
            for col in self.urdf.link_map[link].collisions:
                g = col.geometry
                if g is None:
                    continue
                M = T[names.index(link)] @ (np.eye(4) if col.origin is None else np.asarray(col.origin, dtype=np.float64))
                pose = dict(position=tuple(M[:3, 3].tolist()), rotation=M[:3, :3].tolist())
                if g.box is not None:
                    prims.append(Box(size=tuple(float(v) for v in g.box.size), **pose))
                elif g.cylinder is not None:
                    prims.append(Cylinder(radius=float(g.cylinder.radius), length=float(g.cylinder.length), **pose))
                elif g.sphere is not None:
                    prims.append(Sphere(radius=float(g.sphere.radius), **pose))
                else:
                    raise ValueError(f"{where}: link '{link}' has a mesh collision element; only boxes, cylinders "
                                     "and spheres are exact: leave the link out of exact_links (its spheres are "
                                     "used) or describe it by primitives in the URDF")
            if not prims:
                raise ValueError(f"{where}: link '{link}' has no collision elements")
            out[link] = PrimitiveSDF(prims)
        return out

    # ------------------------------------------------------------------ construction helpers
    def _check_model(self, base_link, end_link) -> None:
        path = self.urdf_path
        links = [l.name for l in self.urdf.robot.links]
        joints = self.urdf.robot.joints
        if not joints:
            raise ValueError(f"URDF file {path} has no joints")
        by_name = {j.name: j for j in joints}
        for j in joints:
            if j.type in ("floating", "planar"):
                raise ValueError(
                    f"URDF file {path}: joint '{j.name}' is a {j.type} joint; URDFRobot supports "
                    f"only {', '.join(_SUPPORTED_JOINTS)} joints"
                )
            if j.type not in _SUPPORTED_JOINTS:
                raise ValueError(f"URDF file {path}: joint '{j.name}' has unknown type {j.type!r}")
            for role, link in (("parent", j.parent), ("child", j.child)):
                if link not in links:
                    raise ValueError(f"URDF file {path}: joint '{j.name}' names unknown {role} link '{link}'")
            if j.type == "fixed":
                continue  # its axis and any <mimic> tag mean nothing
            if j.axis is not None and not np.linalg.norm(j.axis) > 0:
                raise ValueError(f"URDF file {path}: joint '{j.name}' has a zero axis")
            if j.mimic is not None:
                master = by_name.get(j.mimic.joint)
                if master is None or master.type == "fixed":
                    what = "is not a joint" if master is None else "is a fixed joint"
                    raise ValueError(
                        f"URDF file {path}: joint '{j.name}' mimics '{j.mimic.joint}', which {what} "
                        "of the URDF; a mimic joint must follow a moving joint"
                    )
                seen, k = [j.name], master
                while k.mimic is not None and k.type != "fixed":
                    if k.name in seen:
                        raise ValueError(f"URDF file {path}: mimic joints form a loop: {' -> '.join(seen + [k.name])}")
                    seen.append(k.name)
                    k = by_name[k.mimic.joint]
        children = [j.child for j in joints]
        twice = sorted({c for c in children if children.count(c) > 1})
        if twice:
            raise ValueError(f"URDF file {path}: link(s) {twice} are the child of several joints (not a tree)")
        roots = sorted({j.parent for j in joints} - set(children))
        if len(roots) != 1:
            raise ValueError(f"URDF file {path}: expected one root link, found {roots or 'none (a loop)'}")
        for name, role in ((base_link, "base_link"), (end_link, "end_link")):
            if name is not None and name not in links:
                raise ValueError(f"{role} '{name}' is not a link of {path}; its links are: {links}")

    def _planning_joints(self, joints, by_child, base: str, end_link: str | None) -> list[str]:
        """Names of the independent moving joints that plan (any order; the chain orders them)."""
        independent = lambda j: j.type != "fixed" and j.mimic is None  # noqa: E731
        if end_link is not None:
            path, link = [], end_link
            while link != base:
                joint = by_child.get(link)
                if joint is None:
                    raise ValueError(
                        f"end_link '{end_link}' is not below base_link '{base}' in {self.urdf_path.name}; "
                        f"the links above '{end_link}' are {self._ancestors(end_link)}"
                    )
                path.append(joint)
                link = joint.parent
            return [j.name for j in reversed(path) if independent(j)]
        below = set(self._subtree(base))
        return [
            j.name for j in joints.values()
            if independent(j) and j.parent in below and not _is_wheel(j)
        ]

    def _ancestors(self, link: str) -> list[str]:
        out = []
        while self.link_parent.get(link) is not None:
            link = self.link_parent[link]
            out.append(link)
        return out

    def _subtree(self, link: str) -> list[str]:
        children: dict[str, list[str]] = {}
        for child, parent in self.link_parent.items():
            if parent is not None:
                children.setdefault(parent, []).append(child)
        out, stack = [], [link]
        while stack:
            out.append(stack.pop())
            stack.extend(children.get(out[-1], []))
        return out

    def _locked_values(self, joints, planning, given: dict, base, end_link) -> dict[str, float]:
        """Value of every independent moving joint that does not plan; checks ``locked_joints``."""
        path = self.urdf_path.name
        lockable = [n for n, j in joints.items() if j.type != "fixed" and j.mimic is None and n not in planning]
        for name, value in given.items():
            joint = joints.get(name)
            if joint is None:
                raise ValueError(
                    f"locked_joints: '{name}' is not a joint of {path}; the joints that can be "
                    f"locked are {lockable}"
                )
            if joint.type == "fixed":
                raise ValueError(f"locked_joints: joint '{name}' of {path} is fixed; leave it out")
            if joint.mimic is not None:
                raise ValueError(
                    f"locked_joints: joint '{name}' of {path} mimics '{joint.mimic[0]}'; lock "
                    f"'{joint.mimic[0]}' instead (the mimic follows it)"
                )
            if name in planning:
                chain = f"the chain {base} -> {end_link}" if end_link else f"the tree below {base}"
                raise ValueError(
                    f"locked_joints: joint '{name}' of {path} is a planning joint (it moves {chain}); "
                    "to lock it, end the chain before it with end_link= or leave it out of locked_joints"
                )
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"locked_joints: joint '{name}': value must be a number, got {value!r}") from None
            if not math.isfinite(v) or not joint.lower <= v <= joint.upper:
                raise ValueError(
                    f"locked_joints: joint '{name}' = {v!r} is outside its limits "
                    f"[{joint.lower}, {joint.upper}] in {path}; give a value within them"
                )
        return {n: float(given[n]) if n in given else min(max(0.0, joints[n].lower), joints[n].upper)
                for n in lockable}


# ---------------------------------------------------------------------------- the kinematic tree
_WHEEL_WORDS = ("wheel", "caster")


@dataclass(frozen=True)
class _Joint:
    """A URDF joint in float64: ``T_parent_child = origin @ motion(theta)``."""

    name: str
    type: str  # revolute, continuous, prismatic or fixed
    parent: str
    child: str
    origin: np.ndarray  # (4, 4)
    axis: np.ndarray | None  # (3,) unit vector; None for fixed joints
    lower: float  # -inf / +inf where unlimited
    upper: float
    mimic: tuple[str, float, float] | None  # (master, multiplier, offset); None for fixed joints


def _parse_joints(urdf) -> dict[str, _Joint]:
    """The URDF's joints in file order.  The URDF default axis is x (pk's parser defaults to z)."""
    out = {}
    for j in urdf.robot.joints:
        moving = j.type != "fixed"
        axis = None
        if moving:
            axis = np.array([1.0, 0.0, 0.0]) if j.axis is None else np.asarray(j.axis, dtype=np.float64)
            axis = axis / np.linalg.norm(axis)
        lim = j.limit
        unlimited = not moving or j.type == "continuous" or lim is None
        mimic = None
        if moving and j.mimic is not None:
            mult = 1.0 if j.mimic.multiplier is None else float(j.mimic.multiplier)
            off = 0.0 if j.mimic.offset is None else float(j.mimic.offset)
            mimic = (j.mimic.joint, mult, off)
        out[j.name] = _Joint(
            name=j.name, type=j.type, parent=j.parent, child=j.child,
            origin=np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=np.float64),
            axis=axis,
            lower=-math.inf if unlimited or lim.lower is None else float(lim.lower),
            upper=math.inf if unlimited or lim.upper is None else float(lim.upper),
            mimic=mimic,
        )
    return out


def _is_wheel(joint: _Joint) -> bool:
    return joint.type == "continuous" and any(w in joint.child.lower() for w in _WHEEL_WORDS)


def _coordinates(joints, planning, locked) -> dict[str, tuple[str | None, float, float]]:
    """Moving joint -> ``(master, a, b)``: ``theta = a q[master] + b``, or the constant ``b`` (master None)."""
    out: dict[str, tuple[str | None, float, float]] = {n: (n, 1.0, 0.0) for n in planning}
    out.update({n: (None, 0.0, v) for n, v in locked.items()})

    def resolve(name):
        if name not in out:
            src, mult, off = joints[name].mimic
            master, a, b = resolve(src)
            out[name] = (master, mult * a, mult * b + off) if master is not None else (None, 0.0, mult * b + off)
        return out[name]

    for name, joint in joints.items():
        if joint.type != "fixed":
            resolve(name)
    return out


def _motion(joint: _Joint, theta: float) -> np.ndarray:
    """The 4x4 joint motion: rotation by theta about the axis (Rodrigues) or translation theta axis."""
    M = np.eye(4)
    if joint.type == "prismatic":
        M[:3, 3] = theta * joint.axis
    else:
        K = _skew(joint.axis)
        M[:3, :3] = np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * (K @ K)
    return M


def _build_chain(joints, coords, by_child, base: str, path: Path):
    """The pk chain of the whole tree rooted at ``base``, in float64.

    Joints with a constant coordinate (fixed, locked, mimics of locked joints) become fixed joints
    with origin ``origin @ motion(value)``.  The joints between the URDF's root and ``base`` are
    reversed (a fixed joint ``P -> C`` with ``T_PC`` becomes ``C -> P`` with ``T_PC^-1``), so that
    every link of the URDF is in the chain and its frames are expressed in ``base``.
    """
    edges: dict[str, list[tuple[str, str, np.ndarray, _Joint | None]]] = {}  # parent -> children

    def constant(j: _Joint) -> np.ndarray:
        if j.type == "fixed":
            return j.origin
        return j.origin @ _motion(j, coords[j.name][2])

    reversed_joints = set()
    link = base
    while link in by_child:
        j = by_child[link]
        if j.type != "fixed" and coords[j.name][0] is not None:
            raise ValueError(
                f"{path.name}: joint '{j.name}' above base_link '{base}' follows planning joint "
                f"'{coords[j.name][0]}' (a mimic); choose a base_link above it"
            )
        edges.setdefault(link, []).append((j.parent, j.name, np.linalg.inv(constant(j)), None))
        reversed_joints.add(j.name)
        link = j.parent
    for j in joints.values():
        if j.name in reversed_joints:
            continue
        moving = j.type != "fixed" and coords[j.name][0] is not None
        edges.setdefault(j.parent, []).append((j.child, j.name, j.origin if moving else constant(j), j if moving else None))

    def frame(link: str, joint: pk.frame.Joint) -> pk.frame.Frame:
        f = pk.frame.Frame(link, link=pk.frame.Link(link), joint=joint)
        for child, name, offset, moving in edges.get(link, []):
            jtype = "fixed" if moving is None else ("prismatic" if moving.type == "prismatic" else "revolute")
            axis = None if moving is None else torch.tensor(moving.axis, dtype=torch.float64)
            pk_joint = pk.frame.Joint(
                name, offset=pk.Transform3d(matrix=torch.tensor(offset, dtype=torch.float64)),
                joint_type=jtype, axis=axis, dtype=torch.float64,
            )
            f.add_child(frame(child, pk_joint))
        return f

    return pk.Chain(frame(base, pk.frame.Joint(dtype=torch.float64)), dtype=torch.float64)


def _planning_limits(joints, coords, joint_names, path: Path) -> tuple[list[float], list[float]]:
    """Limits of the planning joints, narrowed by the limits of the mimic joints that follow them.

    A follower ``theta_m = a q + b`` within ``[lo_m, hi_m]`` needs ``q`` within
    ``[(lo_m - b) / a, (hi_m - b) / a]`` (ends swapped when ``a < 0``).
    """
    lower = {n: joints[n].lower for n in joint_names}
    upper = {n: joints[n].upper for n in joint_names}
    for name, (master, a, b) in coords.items():
        if master is None or name == master or a == 0.0:
            continue
        j = joints[name]
        lo, hi = (j.lower - b) / a, (j.upper - b) / a
        lo, hi = (hi, lo) if a < 0 else (lo, hi)
        lower[master], upper[master] = max(lower[master], lo), min(upper[master], hi)
        if lower[master] > upper[master]:
            raise ValueError(
                f"{path.name}: the limits of mimic joint '{name}' [{j.lower}, {j.upper}] leave no "
                f"value of its master '{master}' within the master's limits "
                f"[{joints[master].lower}, {joints[master].upper}]"
            )
    return [lower[n] for n in joint_names], [upper[n] for n in joint_names]


def resolve_mesh_path(filename: str, urdf_dir: Path, mesh_dir: Path | None = None, link: str = "?") -> Path:
    """Find a URDF mesh file; FileNotFoundError naming the file and every folder searched.

    ``package://pkg/sub/file`` is tried as ``mesh_dir/pkg/sub/file``, ``mesh_dir/sub/file``, then
    the same under the URDF's folder, then under any ancestor of that folder named ``pkg``;
    relative paths against ``mesh_dir`` then the URDF's folder; ``file://`` and absolute paths as is.
    """
    bases = [b for b in (mesh_dir, urdf_dir) if b is not None]
    if filename.startswith("package://"):
        pkg, _, sub = filename[len("package://"):].partition("/")
        candidates = [c for b in bases for c in (b / pkg / sub, b / sub)]
        candidates += [a / sub for a in (urdf_dir, *urdf_dir.parents) if a.name == pkg]
    elif filename.startswith("file://"):
        candidates = [Path(filename[len("file://"):])]
    elif Path(filename).is_absolute():
        candidates = [Path(filename)]
    else:
        candidates = [b / filename for b in bases]
    for cand in candidates:
        if cand.is_file():
            return cand
    searched = ", ".join(str(c) for c in candidates)
    raise FileNotFoundError(f"mesh file '{filename}' of link '{link}' not found; searched: {searched}")


# ---------------------------------------------------------------------------- fused FK
def _frames_from_chain(chain, chain_joints: list[str], chain_map) -> list[dict]:
    """Per pk frame (pk index order): parent index, static offset (4x4), joint type, axis, and the
    coordinate ``theta = mult q[q_index] + offset`` of its joint (``chain_map`` of :class:`URDFRobot`)."""
    master, mult, off = (t.numpy() for t in chain_map)
    frames = []
    for i in range(len(chain.idx_to_frame)):
        name = chain.idx_to_frame[i]
        frame = chain.find_frame(name)
        path = chain.parents_indices[i].tolist()
        static = np.eye(4)
        for offset in (frame.link.offset, frame.joint.offset):  # pk: local = link_offset @ joint_offset @ motion
            if offset is not None:
                static = static @ offset.get_matrix().detach().to(torch.float64).cpu().numpy()[0]
        jtype = frame.joint.joint_type
        c = chain_joints.index(frame.joint.name) if jtype != "fixed" else -1
        frames.append(dict(
            name=name,
            parent=path[-2] if len(path) > 1 else -1,
            static=static,
            type=jtype,
            axis=frame.joint.axis.detach().to(torch.float64).cpu().numpy(),
            q_index=int(master[c]) if c >= 0 else -1,
            mult=float(mult[c]) if c >= 0 else 1.0,
            offset=float(off[c]) if c >= 0 else 0.0,
        ))
    return frames


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _warm_fk():
    from . import _fk_kernels
    _fk_kernels.warm_up()


_fk_ready = fastcpu.loader(_warm_fk, "forward-kinematics kernel", "the torch path")


def _fk_kernel_usable(q: torch.Tensor) -> bool:
    """True when the compiled FK kernel may evaluate q: no forward-mode tangent asked for, and
    :func:`torch_gvimp.linalg.fastcpu.usable` (CPU float32/float64, no autograd graph, numba, which
    ``TORCH_GVIMP_NO_NUMBA=1`` switches off, and the kernel loaded)."""
    return fwAD.unpack_dual(q).tangent is None and fastcpu.usable(q, ready=_fk_ready)


class _FusedFK:
    """Forward kinematics of selected frames, fused from a pk chain.

    Fixed joints are folded into constants, so the chain reduces to its moving joints ("nodes").
    Node k has parent node p(k) (0 = base), coordinate ``theta = m_k q[..., i_k] + o_k``
    (``m_k = 1, o_k = 0`` but for mimic joints) and a constant
    transform ``C_k`` from its parent's frame to the joint; its frame is
    ``T_k = T_p(k) C_k M_k(theta)`` with ``M_k`` the joint motion: a rotation about the unit axis
    ``a`` (Rodrigues: ``I + sin(theta) K + (1 - cos(theta)) K^2``, ``K = [a]_x``) or a translation
    ``theta a``.  So, with ``W_k = [C_R | C_R K | C_R K^2 | C_t | C_R a]`` (3 x 11, the ``K``
    columns zero for prismatic joints, the last one zero for revolute joints) and
    ``X = R_p(k) W_k`` (one GEMM with a constant right factor, not a batch of 3x3 products)::

        R_k = X[:, 0:3] + sin(theta) X[:, 3:6] + (1 - cos(theta)) X[:, 6:9]
        t_k = X[:, 9] + theta X[:, 10] + t_p(k)

    for every joint type without branching.  The loop runs over joints, never over the batch.
    All node frames are laid side by side, ``H = [R_0 t_0 | R_1 t_1 | ...]`` (3 x 4(K+1) per
    configuration), and the outputs are one more GEMM with a constant block matrix: sphere centres
    ``H [p_j; 1]`` (``p_j`` in its node's frame) or link frames ``H E_l``.

    Args:
        frames: output of :func:`_frames_from_chain`.
        targets: frame name of each output (spheres: one per sphere; links: one per link).
        points: (len(targets), 3) offsets in the target frames, or None for transforms.
    """

    def __init__(self, frames: list[dict], targets: Sequence[str], points: np.ndarray | None):
        index = {f["name"]: i for i, f in enumerate(frames)}
        # Fold fixed joints: every frame becomes (node, E) with E the transform node -> frame.
        node_of, E = [0] * len(frames), [None] * len(frames)
        nodes = [None]  # node 0: the base frame
        for i, f in enumerate(frames):
            p_node, E_p = (0, np.eye(4)) if f["parent"] < 0 else (node_of[f["parent"]], E[f["parent"]])
            if f["type"] == "fixed":
                node_of[i], E[i] = p_node, E_p @ f["static"]
            else:
                nodes.append(dict(parent=p_node, C=E_p @ f["static"], type=f["type"], axis=f["axis"],
                                  q_index=f["q_index"], mult=f["mult"], offset=f["offset"]))
                node_of[i], E[i] = len(nodes) - 1, np.eye(4)
        target_idx = [index[t] for t in targets]
        # Keep only nodes on the path of some target (the ancestors of sphere-carrying links).
        keep = set()
        for i in target_idx:
            k = node_of[i]
            while k and k not in keep:
                keep.add(k)
                k = nodes[k]["parent"]
        kept = sorted(keep)  # parents precede children: pk's frame order is breadth first
        renum = {0: 0, **{k: j + 1 for j, k in enumerate(kept)}}
        self.parent = [renum[nodes[k]["parent"]] for k in kept]
        self.q_index = np.array([nodes[k]["q_index"] for k in kept], dtype=np.int64)
        mult = np.array([nodes[k]["mult"] for k in kept], dtype=np.float64)
        offset = np.array([nodes[k]["offset"] for k in kept], dtype=np.float64)
        # Plain joints skip the affine map, so arms without mimic joints evaluate exactly as before.
        self.has_mimic = bool(np.any(mult != 1.0) or np.any(offset != 0.0))
        # Rigid body of each target: its node (0 = the base's body), renumbered over kept nodes.
        self.body_of_target = [renum[node_of[i]] for i in target_idx]
        K = len(kept)
        W = np.zeros((K, 3, 11))
        for j, k in enumerate(kept):
            nd = nodes[k]
            CR, Ct, a = nd["C"][:3, :3], nd["C"][:3, 3], nd["axis"] / np.linalg.norm(nd["axis"])
            W[j, :, 0:3], W[j, :, 9] = CR, Ct
            if nd["type"] == "revolute":
                Kx = _skew(a)
                W[j, :, 3:6], W[j, :, 6:9] = CR @ Kx, CR @ Kx @ Kx
            elif nd["type"] == "prismatic":
                W[j, :, 10] = CR @ a
            else:
                raise ValueError(f"unsupported joint type {nd['type']!r}")
        n_out, width = len(target_idx), 4 * (K + 1)
        if points is None:
            # Link frames: block (node, link) of E_blk holds E_link.
            out = np.zeros((width, 4 * n_out))
            for l, i in enumerate(target_idx):
                n = renum[node_of[i]]
                out[4 * n: 4 * n + 4, 4 * l: 4 * l + 4] = E[i]
        else:
            points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
            out = np.zeros((width, n_out))
            for j, i in enumerate(target_idx):
                n = renum[node_of[i]]
                out[4 * n: 4 * n + 4, j] = E[i] @ np.r_[points[j], 1.0]  # offset in its node's frame
        self.num_nodes, self.num_out, self.is_points = K, n_out, points is not None
        # The same maps as matrices, for children of the base and the mimic map: GEMMs keep
        # constants out of elementwise ops, which leave torch's fast kernels under forward-mode
        # AD (sphere_centers_jacobian) when one operand is not a dual tensor.
        root = np.zeros((K, 3, 4, 4))          # (node, row i, column j of [R | t], basis term)
        root[:, :, :3, 0], root[:, :, :3, 1], root[:, :, :3, 2] = W[:, :, 0:3], W[:, :, 3:6], W[:, :, 6:9]
        root[:, :, 3, 0], root[:, :, 3, 3] = W[:, :, 9], W[:, :, 10]
        self._consts_np = dict(W=W, out=out, mult=mult, offset=offset, root=root.reshape(K, 12, 4))
        if points is not None:
            # each point's node and homogeneous offset there, for the compiled kernel
            self._consts_np["target_node"] = np.array([renum[node_of[i]] for i in target_idx], dtype=np.int64)
            self._consts_np["target_offset"] = np.stack(
                [out[4 * n: 4 * n + 4, j] for j, n in enumerate(self._consts_np["target_node"])]).reshape(-1, 4)
        self._cache: dict[tuple[torch.dtype, torch.device, int], dict[str, torch.Tensor]] = {}
        self._kernel_cache: dict[tuple[torch.dtype, int], tuple] = {}

    def _consts(self, like: torch.Tensor) -> dict[str, torch.Tensor]:
        """Constants in like's dtype and device, for configurations of like.shape[-1] joints."""
        n = like.shape[-1]
        key = (like.dtype, like.device, n)
        c = self._cache.get(key)
        if c is None:
            as_t = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=like.dtype).to(like.device)  # noqa: E731
            K = self.num_nodes
            affine = np.zeros((K, n + 1))  # θ = A [q; 1]: mult at the joint's column, offset last
            affine[np.arange(K), self.q_index], affine[:, n] = self._consts_np["mult"], self._consts_np["offset"]
            c = dict(
                Wt=as_t(self._consts_np["W"].transpose(0, 2, 1)),  # (K, 11, 3)
                outT=as_t(self._consts_np["out"].T),  # (outputs, 4(K+1))
                base=as_t(np.eye(3, 4)[:, :, None]),  # (3, 4, 1)
                q_index=torch.as_tensor(self.q_index, device=like.device),
                affine=as_t(affine),  # (K, n+1)
                root=as_t(self._consts_np["root"]),  # (K, 12, 4): [R | t] = X_k [1; sin; vers; θ]
            )
            self._cache[key] = c
        return c

    def _frames(self, q: torch.Tensor, c: dict) -> torch.Tensor:
        """q: (M, n) -> H: (3, 4(K+1), M), the [R | t] of every node side by side; node 0 = base.

        The batch is the last (contiguous) axis, so every elementwise op runs on rows of length M
        and every product is a GEMM with M columns.
        """
        M = q.shape[0]
        blocks = [c["base"].expand(3, 4, M)]
        if self.num_nodes:
            ones = q.new_ones(1, M)
            if self.has_mimic:
                theta = torch.matmul(c["affine"], torch.cat([q.t(), ones]))  # (K, M)
            else:
                theta = q.index_select(-1, c["q_index"]).t().contiguous()  # (K, M)
            sin, vers = torch.sin(theta), 1.0 - torch.cos(theta)
            Rs, ts = [None], [None]
            for k, p in enumerate(self.parent):
                if p == 0:                                   # X constant: one GEMM for [R | t]
                    basis = torch.cat([ones, sin[k:k + 1], vers[k:k + 1], theta[k:k + 1]])  # (4, M)
                    Rt = torch.matmul(c["root"][k], basis).reshape(3, 4, M)
                    R, t = Rt[:, :3], Rt[:, 3]
                else:
                    X = torch.matmul(c["Wt"][k], Rs[p])  # (3, 11, M): R_p W_k
                    R = torch.addcmul(torch.addcmul(X[:, 0:3], sin[k], X[:, 3:6]), vers[k], X[:, 6:9])
                    t = torch.addcmul(X[:, 9], theta[k], X[:, 10])
                if p:
                    t = t + ts[p]
                Rs.append(R)
                ts.append(t)
                blocks += [R, t.unsqueeze(1)]
        return torch.cat(blocks, dim=1)

    def _kernel_args(self, q: torch.Tensor) -> tuple:
        """The compiled kernel's constants in q's dtype: (A (K, n+1), parent (K,), W (K, 3, 11),
        target nodes (S,), target offsets (S, 4)), numpy arrays."""
        n = q.shape[-1]
        key = (q.dtype, n)
        hit = self._kernel_cache.get(key)
        if hit is None:
            dt = torch.empty(0, dtype=q.dtype).numpy().dtype
            K, c = self.num_nodes, self._consts_np
            A = np.zeros((K, n + 1), dtype=dt)
            A[np.arange(K), self.q_index], A[:, n] = c["mult"], c["offset"]
            hit = self._kernel_cache[key] = (A, np.asarray(self.parent, dtype=np.int64).reshape(K),
                                             np.ascontiguousarray(c["W"], dtype=dt), c["target_node"],
                                             np.ascontiguousarray(c["target_offset"], dtype=dt))
        return hit

    def compiled_points(self, q: torch.Tensor, dims: int = 3, jacobian: bool = False):
        """The target points (M, S, dims) at q (M, n) by the compiled kernel
        (:mod:`torch_gvimp.robots._fk_kernels`), and with ``jacobian`` their Jacobian
        (M, S, dims, n) (else None); None where the kernel cannot stand in for the torch path (not
        CPU float32/float64, an autograd graph or a forward-mode tangent asked for, numba off)."""
        if not (self.is_points and _fk_kernel_usable(q)):
            return None
        from . import _fk_kernels
        qq = q.detach().contiguous()
        M, n = qq.shape
        out = torch.empty(M, self.num_out, dims, dtype=qq.dtype)
        jac = torch.empty(M if jacobian else 0, self.num_out, dims, n, dtype=qq.dtype)
        _fk_kernels._points(qq.numpy(), *self._kernel_args(qq), dims, jacobian, out.numpy(), jac.numpy())
        return out, (jac if jacobian else None)

    def points(self, q: torch.Tensor, dims: int = 3) -> torch.Tensor:
        """q: (..., n) -> (..., S, dims) target points in the base frame (first ``dims`` coordinates)."""
        lead, M = q.shape[:-1], q[..., 0].numel()
        fast = self.compiled_points(q.reshape(M, q.shape[-1]), dims)
        if fast is not None:
            return fast[0].reshape(*lead, self.num_out, dims)
        c = self._consts(q)
        H = self._frames(q.reshape(M, q.shape[-1]), c)
        out = torch.matmul(c["outT"], H[:dims])  # (dims, S, M)
        return out.permute(2, 1, 0).contiguous().reshape(*lead, self.num_out, dims)

    def transforms(self, q: torch.Tensor) -> torch.Tensor:
        """q: (..., n) -> (..., L, 4, 4) target frames in the base frame."""
        c = self._consts(q)
        lead, M = q.shape[:-1], q[..., 0].numel()
        H = self._frames(q.reshape(M, q.shape[-1]), c)
        top = torch.matmul(c["outT"], H).reshape(3, self.num_out, 4, M).permute(3, 1, 0, 2)  # (M, L, 3, 4)
        bottom = H.new_tensor([0.0, 0.0, 0.0, 1.0]).expand(M, self.num_out, 1, 4)
        return torch.cat([top, bottom], dim=-2).reshape(*lead, self.num_out, 4, 4)


def _coverage(coverage, sphere_set: Mapping[str, np.ndarray], source: str) -> torch.Tensor | None:
    """(S,) float64 per sphere, in sphere order: how far (m) its link's collision surface may lie
    outside the link's spheres, from a float (every link) or {link: metres} (every link that has
    spheres); None when unknown."""
    if coverage is None:
        return None
    if isinstance(coverage, Mapping):
        missing = [k for k in sphere_set if k not in coverage]
        extra = [k for k in coverage if k not in sphere_set]
        if missing or extra:
            what = "; ".join(x for x in (f"missing {missing}" if missing else "",
                                         f"links without spheres {extra}" if extra else "") if x)
            raise ValueError(f"coverage must give every link with spheres ({source}) one value ({what}); "
                             f"write one number for all links, e.g. coverage: 0.01, or {{link: metres}} "
                             f"for each of {list(sphere_set)}")
        per = {k: coverage[k] for k in sphere_set}
    else:
        per = {k: coverage for k in sphere_set}
    bad = {k: v for k, v in per.items() if not (isinstance(v, (int, float)) and not isinstance(v, bool)
                                                 and math.isfinite(v) and v >= 0)}
    if bad:
        raise ValueError(f"coverage values must be finite metres >= 0, got {bad}; e.g. coverage: 0.01")
    return torch.tensor([float(per[k]) for k, v in sphere_set.items() for _ in range(len(v))], dtype=torch.float64)
