"""URDF arms: pytorch-kinematics for the chain, yourdfpy + trimesh for the geometry, a fused FK.

pytorch-kinematics (pk) parses the URDF and is the source of truth for the kinematic structure:
the tree of frames, joint types, axes and the order of the joints in ``q``.  Its generic forward
pass builds a 4x4 transform for every frame and is the bottleneck when a planner evaluates
10^4-10^5 configurations per iteration, so :class:`URDFRobot` evaluates the same chain fused for the
sphere model (:class:`_FusedFK`): fixed joints are folded into constants, each moving joint's
local rotation is an affine function of ``(sin q, 1 - cos q)`` with constant 3x3 coefficients,
and only the frames that carry spheres (and their ancestors) are composed.

Two details of pk's URDF parser are corrected before the chain is used:

* it rounds joint origins to float32 (``rpy`` is converted in float32), which limits any float64
  FK to ~1e-7; the origins are re-read in float64 from the URDF (via yourdfpy) and the pk chain
  is rebuilt in float64 from those frames, so pk's own ``forward_kinematics`` and the fused FK
  agree to rounding error (a test holds them equal to 1e-10);
* it defaults a missing ``<axis>`` to z, the URDF specification to x; the specification wins.
"""

from __future__ import annotations

import copy
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pytorch_kinematics as pk
import torch
import trimesh
import yourdfpy

from . import spheres as sph
from .base import Robot

_SUPPORTED_JOINTS = ("revolute", "continuous", "prismatic", "fixed")


class URDFRobot(Robot):
    """A URDF arm with collision spheres attached to its links.

    Args:
        urdf_path: the URDF file.
        spheres: a YAML sphere file (``link: [[x, y, z, r], ...]``, offsets in the link frame), a
            dict of the same form, or None to fit spheres to the collision geometry
            (:func:`torch_gvimp.robots.spheres.fit_spheres`).
        mesh_dir: folder against which ``package://pkg/...`` and relative mesh paths are resolved
            first (tried as ``mesh_dir/pkg/...`` then ``mesh_dir/...``), before the URDF's folder.
        base_link: root of the chain (default: the URDF's root link).  FK is expressed in it.
        end_link: when given, a serial chain from ``base_link`` to ``end_link``
            (``pk.build_serial_chain_from_urdf``); otherwise the whole tree.
        workspace_dim: 3, or 2 for planar arms (centres projected to the x-y plane: z dropped).
        fit_tolerance: fitting only: surface points may lie this far (m) outside the spheres.
        max_spheres_per_link: fitting only: at most this many spheres per link.

    Attributes:
        chain: the pk chain (float64), in the base frame.
        link_names: the chain's links (pk frame order).
        spheres: dict link -> (k, 4) float64 rows ``[x, y, z, r]`` in that link's frame; its order
            is the sphere order of :meth:`sphere_centers`.
        sphere_link_names: (S,) the link of every sphere.
        sphere_file: the sphere file given (None for fitted spheres or a dict); the skipped
            self-collision pairs are read from its sibling ``.srdf`` when there is one.

    Joints may be revolute, continuous (limits ``±inf``), prismatic or fixed; mimic, floating and
    planar joints raise a ValueError naming the joint.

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
    ):
        if workspace_dim not in (2, 3):
            raise ValueError(f"workspace_dim must be 2 or 3, got {workspace_dim!r}")
        if spheres is None and not (fit_tolerance >= 0 and max_spheres_per_link >= 1):
            raise ValueError(
                f"fit_tolerance must be >= 0 and max_spheres_per_link >= 1, got {fit_tolerance!r}, "
                f"{max_spheres_per_link!r}"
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

        self.chain = self._build_chain(data, base_link, end_link)
        self.link_names: list[str] = [self.chain.idx_to_frame[i] for i in range(len(self.chain.idx_to_frame))]
        joint_names = list(self.chain.get_joint_parameter_names())
        lower, upper = [], []
        for name in joint_names:
            joint = self.urdf.joint_map[name]
            lim = joint.limit
            unlimited = joint.type == "continuous" or lim is None
            lower.append(-math.inf if unlimited or lim.lower is None else float(lim.lower))
            upper.append(math.inf if unlimited or lim.upper is None else float(lim.upper))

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
                f"{source} names link(s) {unknown} that are not in the chain of {path.name}; "
                f"its links are: {self.link_names}"
            )
        sphere_set = {k: v for k, v in sphere_set.items() if len(v)}
        if not sphere_set:
            raise ValueError(
                f"{source}: no collision spheres for {path} (no link of the chain has collision "
                "geometry or sphere rows); pass spheres="
            )
        self.spheres: dict[str, np.ndarray] = sphere_set
        # where the spheres came from: its sibling .srdf holds the skipped self-collision pairs
        self.sphere_file = None if spheres is None or isinstance(spheres, Mapping) else Path(spheres)
        self.sphere_link_names: list[str] = [k for k, v in sphere_set.items() for _ in range(len(v))]
        radii = np.concatenate([v[:, 3] for v in sphere_set.values()])
        limits = (torch.tensor(lower, dtype=torch.float64), torch.tensor(upper, dtype=torch.float64))
        super().__init__(radii=radii, joint_names=joint_names, workspace_dim=workspace_dim, joint_limits=limits)

        frames = _frames_from_chain(self.chain, joint_names)
        offsets = np.concatenate([v[:, :3] for v in sphere_set.values()])
        self._sphere_fk = _FusedFK(frames, self.sphere_link_names, offsets)
        self._link_fk = _FusedFK(frames, self.link_names, None)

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
            raise ValueError(f"unknown link(s) {missing}; the chain's links are {self.link_names}")
        idx = torch.tensor([self.link_names.index(name) for name in links], device=T.device)
        return T.index_select(-3, idx)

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
        """Fit covering spheres to every link of the chain that has collision geometry."""
        fitted = {}
        for link in self.link_names:
            parts = self.collision_parts(link)
            if parts:
                fitted[link] = sph.fit_spheres(parts, tolerance=tolerance, max_spheres=max_spheres_per_link)
        return fitted

    def save_spheres(self, path: str | Path) -> Path:
        """Write this robot's spheres as a YAML sphere file (round-trips exactly)."""
        return sph.save_spheres(path, self.spheres, header=f"collision spheres for {self.urdf_path.name}")

    # ------------------------------------------------------------------ construction helpers
    def _check_model(self, base_link, end_link) -> None:
        path = self.urdf_path
        links = [l.name for l in self.urdf.robot.links]
        joints = self.urdf.robot.joints
        if not joints:
            raise ValueError(f"URDF file {path} has no joints")
        for j in joints:
            if j.type in ("floating", "planar"):
                raise ValueError(
                    f"URDF file {path}: joint '{j.name}' is a {j.type} joint; URDFRobot supports "
                    f"only {', '.join(_SUPPORTED_JOINTS)} joints"
                )
            if j.type not in _SUPPORTED_JOINTS:
                raise ValueError(f"URDF file {path}: joint '{j.name}' has unknown type {j.type!r}")
            if j.mimic is not None:
                raise ValueError(
                    f"URDF file {path}: joint '{j.name}' mimics joint '{j.mimic.joint}'; mimic joints "
                    "are not supported (give every joint its own coordinate)"
                )
            for role, link in (("parent", j.parent), ("child", j.child)):
                if link not in links:
                    raise ValueError(f"URDF file {path}: joint '{j.name}' names unknown {role} link '{link}'")
            if j.type != "fixed" and j.axis is not None and not np.linalg.norm(j.axis) > 0:
                raise ValueError(f"URDF file {path}: joint '{j.name}' has a zero axis")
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

    def _build_chain(self, data: bytes, base_link, end_link):
        # pk parses the URDF once; its frames are then given float64 origins and the URDF's axes.
        if end_link is not None:
            parsed = pk.build_serial_chain_from_urdf(data, end_link, base_link or "")
        else:
            parsed = pk.build_chain_from_urdf(data)
        by_child = {j.child: j for j in self.urdf.robot.joints}
        for name in parsed.get_frame_names(exclude_fixed=False):
            frame = parsed.find_frame(name)
            if frame.link.offset is not None:
                frame.link.offset = pk.Transform3d(matrix=frame.link.offset.get_matrix().to(torch.float64))
            joint = by_child.get(name)
            if joint is None or frame.joint.offset is None:
                continue  # the chain's root: pk gives it no joint
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=np.float64)
            frame.joint.offset = pk.Transform3d(matrix=torch.tensor(origin, dtype=torch.float64))
            axis = np.array([1.0, 0.0, 0.0]) if joint.axis is None else np.asarray(joint.axis, dtype=np.float64)
            frame.joint.axis = torch.tensor(axis / np.linalg.norm(axis), dtype=torch.float64)
        if end_link is not None:
            return pk.SerialChain(parsed, end_link, "", dtype=torch.float64)
        root = parsed.find_frame(parsed.idx_to_frame[0])
        if base_link is not None and base_link != root.name:
            root = copy.deepcopy(parsed.find_frame(base_link))
            root.joint = pk.frame.Joint(dtype=torch.float64)
            root.link.offset = None
        return pk.Chain(root, dtype=torch.float64)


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
def _frames_from_chain(chain, joint_names: list[str]) -> list[dict]:
    """Per pk frame (pk index order): parent index, static offset (4x4), joint type, axis, q index."""
    frames = []
    for i in range(len(chain.idx_to_frame)):
        name = chain.idx_to_frame[i]
        frame = chain.find_frame(name)
        path = chain.parents_indices[i].tolist()
        static = np.eye(4)
        for off in (frame.link.offset, frame.joint.offset):  # pk: local = link_offset @ joint_offset @ motion
            if off is not None:
                static = static @ off.get_matrix().detach().to(torch.float64).cpu().numpy()[0]
        jtype = frame.joint.joint_type
        frames.append(dict(
            name=name,
            parent=path[-2] if len(path) > 1 else -1,
            static=static,
            type=jtype,
            axis=frame.joint.axis.detach().to(torch.float64).cpu().numpy(),
            q_index=joint_names.index(frame.joint.name) if jtype != "fixed" else -1,
        ))
    return frames


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class _FusedFK:
    """Forward kinematics of selected frames, fused from a pk chain.

    Fixed joints are folded into constants, so the chain reduces to its moving joints ("nodes").
    Node k has parent node p(k) (0 = base), coordinate ``theta = q[..., i_k]`` and a constant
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
                nodes.append(dict(parent=p_node, C=E_p @ f["static"], type=f["type"],
                                  axis=f["axis"], q_index=f["q_index"]))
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
        self._consts_np = dict(W=W, out=out)
        self._cache: dict[tuple[torch.dtype, torch.device], dict[str, torch.Tensor]] = {}

    def _consts(self, like: torch.Tensor) -> dict[str, torch.Tensor]:
        key = (like.dtype, like.device)
        c = self._cache.get(key)
        if c is None:
            as_t = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=like.dtype).to(like.device)  # noqa: E731
            c = dict(
                W=as_t(self._consts_np["W"][..., None]),  # (K, 3, 11, 1): X for a child of the base
                Wt=as_t(self._consts_np["W"].transpose(0, 2, 1)),  # (K, 11, 3)
                outT=as_t(self._consts_np["out"].T),  # (outputs, 4(K+1))
                base=as_t(np.eye(3, 4)[:, :, None]),  # (3, 4, 1)
                q_index=torch.as_tensor(self.q_index, device=like.device),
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
            theta = q.index_select(-1, c["q_index"]).t().contiguous()  # (K, M)
            sin, vers = torch.sin(theta), 1.0 - torch.cos(theta)
            Rs, ts = [None], [None]
            for k, p in enumerate(self.parent):
                X = c["W"][k] if p == 0 else torch.matmul(c["Wt"][k], Rs[p])  # (3, 11, M): R_p W_k
                R = torch.addcmul(torch.addcmul(X[:, 0:3], sin[k], X[:, 3:6]), vers[k], X[:, 6:9])
                t = torch.addcmul(X[:, 9], theta[k], X[:, 10])
                if p:
                    t = t + ts[p]
                Rs.append(R)
                ts.append(t)
                blocks += [R, t.unsqueeze(1)]
        return torch.cat(blocks, dim=1)

    def points(self, q: torch.Tensor, dims: int = 3) -> torch.Tensor:
        """q: (..., n) -> (..., S, dims) target points in the base frame (first ``dims`` coordinates)."""
        c = self._consts(q)
        lead, M = q.shape[:-1], q[..., 0].numel()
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
