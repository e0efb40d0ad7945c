"""An independent collision judge: yourdfpy forward kinematics and the URDF's collision meshes
checked with python-fcl.

Nothing here comes from the planner: the kinematics are yourdfpy's (mimic joints included, as
yourdfpy handles them), the geometry is the URDF's own ``<collision>`` elements (meshes as fcl BVH
models, box / cylinder / sphere as fcl primitives), the scene is a list of
:class:`~torch_gvimp.judge.scene.Obstacle`, and the skipped self-collision pairs come from an SRDF
or from this module's own sampling.

A configuration passes when
- no collision object of the robot intersects an obstacle (``env_clear``),
- no two links of a pair that is not skipped intersect (``self_clear``),
- every planning joint is within its limits up to ``limit_tol`` (``limit_violation`` ≤ tol).

Distances (``min_env_distance``, ``min_self_distance``) are fcl's exact distances between the
meshes / primitives when apart; in contact they are ≤ 0 (minus fcl's reported contact depth, a
lower bound on the penetration for meshes).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import fcl
import numpy as np
import trimesh
import yourdfpy

from .scene import Obstacle

__all__ = ["MeshJudge", "Verdict", "PathVerdict", "srdf_disabled_pairs"]


@dataclass(frozen=True)
class Verdict:
    """The judge's verdict on one configuration.

    Attributes:
        env_clear: no robot geometry intersects the scene.
        self_clear: no pair of links that is checked intersects.
        min_env_distance: smallest robot–scene distance (m; ≤ 0 in contact; inf without a scene;
            nan when distances were not asked for and the robot is clear).
        min_self_distance: smallest distance over the checked link pairs (same conventions).
        limit_violation: largest amount (rad or m) by which a planning joint leaves its limits.
        ok: env_clear and self_clear and limit_violation ≤ the judge's ``limit_tol``.
    """

    env_clear: bool
    self_clear: bool
    min_env_distance: float
    min_self_distance: float
    limit_violation: float
    ok: bool


@dataclass(frozen=True)
class PathVerdict:
    """The judge's verdict on a sequence of configurations (T, n).

    Attributes:
        env_clear, self_clear, limits_ok, ok: over every configuration.
        min_env_distance, min_self_distance: minima over the configurations (nan when not asked).
        limit_violation: largest over the configurations.
        first_failure: index of the first configuration that fails, or -1.
        states: T.
    """

    env_clear: bool
    self_clear: bool
    limits_ok: bool
    ok: bool
    min_env_distance: float
    min_self_distance: float
    limit_violation: float
    first_failure: int
    states: int


def srdf_disabled_pairs(srdf_path) -> set:
    """The ``<disable_collisions link1= link2=>`` pairs of an SRDF, as frozensets of two names."""
    root = ET.parse(str(srdf_path)).getroot()
    return {frozenset((e.get("link1"), e.get("link2"))) for e in root.iter("disable_collisions")
            if e.get("link1") and e.get("link2") and e.get("link1") != e.get("link2")}


def _resolve(filename: str, urdf_dir: Path, mesh_dir: Path | None) -> str:
    """A mesh file name of a URDF (``package://pkg/rel``, ``file://``, relative) → an existing path."""
    name = filename
    if name.startswith("file://"):
        name = name[len("file://"):]
    candidates = []
    if name.startswith("package://"):
        pkg, _, rel = name[len("package://"):].partition("/")
        if mesh_dir is not None:
            candidates += [mesh_dir / rel, mesh_dir / pkg / rel, mesh_dir / Path(rel).name]
        for folder in [urdf_dir, *urdf_dir.parents]:
            candidates += [folder / rel] if folder.name == pkg else []
            candidates += [folder / pkg / rel]
    else:
        p = Path(name)
        candidates += [p] if p.is_absolute() else [urdf_dir / p]
        if mesh_dir is not None:
            candidates += [mesh_dir / p, mesh_dir / p.name]
    for c in candidates:
        if c.is_file():
            return str(c)
    raise FileNotFoundError(f"mesh {filename!r} of the URDF not found (tried {len(candidates)} places, e.g. "
                            f"{[str(c) for c in candidates[:3]]}); pass mesh_dir= the folder that holds it")


def _origin(element) -> np.ndarray:
    return np.eye(4) if element is None or element.origin is None else np.asarray(element.origin, dtype=np.float64)


def _bvh(vertices, faces) -> fcl.BVHModel:
    model = fcl.BVHModel()
    model.beginModel(len(vertices), len(faces))
    model.addSubModel(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int32))
    model.endModel()
    return model


def _box_geometry(size) -> fcl.BVHModel:
    """A box as a 12-triangle BVH model. fcl's primitive box–box distance (GJK) is not exact: two
    0.2 m cubes, one turned by 45°, came out 8.9 mm too far apart, more than the 3–10 mm a grasp
    leaves; distances involving a triangle mesh are exact (tests/test_judge.py)."""
    m = trimesh.creation.box(extents=[float(s) for s in size])
    return _bvh(m.vertices, m.faces)


def _fcl_geometry(geometry, urdf_dir: Path, mesh_dir: Path | None, cache: dict):
    """fcl geometry of one URDF ``<geometry>`` (box / cylinder / sphere / mesh), or None."""
    if geometry.box is not None:
        return _box_geometry(geometry.box.size)
    if geometry.cylinder is not None:
        return fcl.Cylinder(float(geometry.cylinder.radius), float(geometry.cylinder.length))
    if geometry.sphere is not None:
        return fcl.Sphere(float(geometry.sphere.radius))
    if geometry.mesh is not None:
        path = _resolve(geometry.mesh.filename, urdf_dir, mesh_dir)
        scale = geometry.mesh.scale
        scale = (1.0, 1.0, 1.0) if scale is None else tuple(np.broadcast_to(np.asarray(scale, float), (3,)))
        key = (path, scale)
        if key not in cache:
            mesh = trimesh.load(path, force="mesh")
            cache[key] = _bvh(np.asarray(mesh.vertices, dtype=np.float64) * np.asarray(scale), mesh.faces)
        return cache[key]
    return None


def _transform(T: np.ndarray) -> fcl.Transform:
    return fcl.Transform(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def obstacle_geometry(o: Obstacle):
    """fcl geometry of a scene obstacle (a box as a triangle mesh, see :func:`_box_geometry`)."""
    if o.kind == "box":
        return _box_geometry(o.dims)
    if o.kind == "cylinder":
        return fcl.Cylinder(o.dims[0], o.dims[1])
    return fcl.Sphere(o.dims[0])


class MeshJudge:
    """Collision and limit checks of configurations of a URDF robot on its collision meshes.

    Args:
        urdf_path: the URDF (its ``<collision>`` geometry is what is checked).
        joint_names: the planning joints, in the order of q (default: yourdfpy's actuated joints
            that are not in ``locked``).
        locked: {joint name: value} of the actuated joints that are not planning joints; every
            other actuated non-planning joint sits at 0 clamped into its limits. Mimic joints follow
            their masters (yourdfpy).
        srdf: an SRDF whose ``disable_collisions`` pairs are skipped in the self check.
        skip_pairs: pairs of link names to skip instead (iterable of 2-tuples); with neither
            ``srdf`` nor ``skip_pairs`` the pairs are computed (:meth:`compute_skipped_pairs`).
        mesh_dir: where to look for meshes the URDF names by ``package://`` or relative paths.
        obstacles: the scene (list of :class:`Obstacle`); :meth:`set_scene` replaces it.
        limit_tol: tolerated joint-limit violation (rad or m).
        skip_samples: random configurations used when the skipped pairs are computed.
        seed: of those samples.

    Example:
        >>> judge = MeshJudge("ur5_gripper.urdf", srdf="ur5_gripper.srdf")   # doctest: +SKIP
        >>> judge.set_scene([box((1, 1, 0.05), (0.6, 0, -0.1))])             # doctest: +SKIP
        >>> judge.check(np.zeros(6)).ok                                       # doctest: +SKIP
    """

    def __init__(self, urdf_path, joint_names=None, locked=None, srdf=None, skip_pairs=None, mesh_dir=None,
                 obstacles=(), limit_tol: float = 1e-6, skip_samples: int = 2000, seed: int = 0):
        path = Path(urdf_path).expanduser().resolve()
        if not path.is_file():
            raise FileNotFoundError(f"URDF not found: {path}")
        self.urdf_path = path
        mdir = None if mesh_dir is None else Path(mesh_dir).expanduser().resolve()
        self.urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=True,
                                       load_collision_meshes=False, build_collision_scene_graph=False)
        actuated = list(self.urdf.actuated_joint_names)
        locked = dict(locked or {})
        unknown = [k for k in locked if k not in actuated]
        if unknown:
            raise ValueError(f"locked joints {unknown} are not actuated joints of {path.name}; "
                             f"actuated (mimic followers excluded): {actuated}")
        if joint_names is None:
            joint_names = [j for j in actuated if j not in locked]
        joint_names = list(joint_names)
        bad = [j for j in joint_names if j not in actuated]
        if bad or len(set(joint_names)) != len(joint_names):
            raise ValueError(f"joint_names must be distinct actuated joints of {path.name}, got {joint_names}; "
                             f"actuated: {actuated}")
        both = set(joint_names) & set(locked)
        if both:
            raise ValueError(f"joints {sorted(both)} are both planning joints and locked; drop them from one")
        self.joint_names = joint_names
        self.dof = len(joint_names)
        self._index = np.array([actuated.index(j) for j in joint_names], dtype=np.int64)
        lo, hi = [], []
        for name in actuated:
            lim = self.urdf.joint_map[name].limit
            cont = self.urdf.joint_map[name].type == "continuous" or lim is None or lim.lower is None
            lo.append(-math.inf if cont else float(lim.lower))
            hi.append(math.inf if cont else float(lim.upper))
        lo, hi = np.array(lo), np.array(hi)
        self.lower, self.upper = lo[self._index], hi[self._index]
        base = np.array([locked.get(name, 0.0) for name in actuated], dtype=np.float64)
        free = np.array([name not in locked for name in actuated])
        base[free] = np.clip(0.0, lo[free], hi[free])
        for name, v in locked.items():
            i = actuated.index(name)
            if not lo[i] - 1e-9 <= v <= hi[i] + 1e-9:
                raise ValueError(f"locked value {v} of {name!r} is outside its limits [{lo[i]}, {hi[i]}]")
        self._base_cfg = base
        self.locked = locked
        self.limit_tol = float(limit_tol)

        # the collision geometry: one fcl object per <collision> element, grouped by link
        cache, self._objects, self._object_link, self._local = {}, [], [], []
        for link in self.urdf.robot.links:
            for c in link.collisions:
                g = _fcl_geometry(c.geometry, path.parent, mdir, cache)
                if g is None:
                    continue
                self._objects.append(fcl.CollisionObject(g, fcl.Transform()))
                self._object_link.append(link.name)
                self._local.append(_origin(c))
        if not self._objects:
            raise ValueError(f"{path.name} has no <collision> geometry: nothing to judge")
        self.links = sorted(set(self._object_link), key=self._object_link.index)
        self._robot_manager = fcl.DynamicAABBTreeCollisionManager()
        self._robot_manager.registerObjects(self._objects)
        self._robot_manager.setup()
        self._link_objects = {l: [k for k, m in enumerate(self._object_link) if m == l] for l in self.links}
        self.set_scene(obstacles)

        if srdf is not None and skip_pairs is not None:
            raise ValueError("give srdf= or skip_pairs=, not both")
        if srdf is not None:
            self.skipped = {p for p in srdf_disabled_pairs(srdf) if p <= set(self.links)}
            self.skip_source = f"srdf {Path(srdf).name}"
        elif skip_pairs is not None:
            self.skipped = {frozenset(p) for p in skip_pairs}
            self.skip_source = "given"
        else:
            self.skipped, self.always_colliding = self.compute_skipped_pairs(skip_samples, seed)
            self.skip_source = f"computed ({skip_samples} samples, seed {seed})"
        self.pairs = [(a, b) for i, a in enumerate(self.links) for b in self.links[i + 1:]
                      if frozenset((a, b)) not in self.skipped]

    # -----------------------------------------------------------------------------------------
    def set_scene(self, obstacles) -> None:
        """Replace the scene by ``obstacles`` (list of :class:`Obstacle` or of their dicts)."""
        obs = [o if isinstance(o, Obstacle) else Obstacle.from_dict(o) for o in obstacles]
        self.obstacles = obs
        self._env_objects = []
        for o in obs:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = o.rotation, o.position
            self._env_objects.append(fcl.CollisionObject(obstacle_geometry(o), _transform(T)))
        self._env_manager = fcl.DynamicAABBTreeCollisionManager()
        if self._env_objects:
            self._env_manager.registerObjects(self._env_objects)
        self._env_manager.setup()

    def full_cfg(self, q) -> np.ndarray:
        """yourdfpy's actuated configuration with the planning joints at q (n,) and the rest locked."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        if q.shape[0] != self.dof:
            raise ValueError(f"q must have {self.dof} entries (joints {self.joint_names}), got {q.shape[0]}")
        cfg = self._base_cfg.copy()
        cfg[self._index] = q
        return cfg

    def link_poses(self, q) -> dict:
        """{link: (4, 4) pose in the URDF's base frame} of the links with collision geometry at q (n,)."""
        self.urdf.update_cfg(self.full_cfg(q))
        return {l: self.urdf.get_transform(l) for l in self.links}

    def link_pose(self, q, link: str) -> np.ndarray:
        """(4, 4) pose of any link at q (n,), by yourdfpy."""
        self.urdf.update_cfg(self.full_cfg(q))
        return np.asarray(self.urdf.get_transform(link))

    def _place(self, q) -> None:
        poses = self.link_poses(q)
        for obj, link, local in zip(self._objects, self._object_link, self._local):
            obj.setTransform(_transform(poses[link] @ local))
        self._robot_manager.update()

    def _env(self, distances: bool) -> tuple[bool, float]:
        if not self._env_objects:
            return True, math.inf
        cdata = fcl.CollisionData(request=fcl.CollisionRequest(num_max_contacts=8, enable_contact=distances))
        self._robot_manager.collide(self._env_manager, cdata, fcl.defaultCollisionCallback)
        if cdata.result.is_collision:
            depth = max([c.penetration_depth for c in cdata.result.contacts] or [0.0])
            return False, -abs(depth)
        if not distances:
            return True, math.nan
        ddata = fcl.DistanceData()
        self._robot_manager.distance(self._env_manager, ddata, fcl.defaultDistanceCallback)
        return True, float(ddata.result.min_distance)

    def _self(self, distances: bool) -> tuple[bool, float]:
        best, clear = math.inf, True
        req = fcl.CollisionRequest(num_max_contacts=1, enable_contact=distances)
        dreq = fcl.DistanceRequest()
        for a, b in self.pairs:
            for i in self._link_objects[a]:
                for j in self._link_objects[b]:
                    res = fcl.CollisionResult()
                    if fcl.collide(self._objects[i], self._objects[j], req, res):
                        clear = False
                        depth = max([c.penetration_depth for c in res.contacts] or [0.0])
                        best = min(best, -abs(depth))
                        if not distances:
                            return False, best
                    elif distances:
                        best = min(best, float(fcl.distance(self._objects[i], self._objects[j], dreq,
                                                            fcl.DistanceResult())))
        return clear, (best if distances or not clear else math.nan)

    def limit_violation(self, q) -> float:
        """max(0, lower − q, q − upper) over the planning joints of q (n,)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        return float(np.maximum(0.0, np.maximum(self.lower - q, q - self.upper)).max(initial=0.0))

    def check(self, q, distances: bool = True) -> Verdict:
        """The :class:`Verdict` on one configuration q (n,).

        ``distances=False`` only decides collisions (faster; the distances are then nan unless
        in contact), as a sampling planner's validity checker needs."""
        self._place(q)
        env_ok, env_d = self._env(distances)
        self_ok, self_d = self._self(distances)
        viol = self.limit_violation(q)
        return Verdict(env_ok, self_ok, env_d, self_d, viol, env_ok and self_ok and viol <= self.limit_tol)

    def is_valid(self, q) -> bool:
        """Fast yes/no: inside the limits, clear of the scene and of itself (no distances)."""
        if self.limit_violation(q) > self.limit_tol:
            return False
        self._place(q)
        return self._env(False)[0] and self._self(False)[0]

    def check_path(self, qs, distances: bool = True) -> PathVerdict:
        """The :class:`PathVerdict` over configurations qs (T, n) (e.g. a plan GP-interpolated at 10
        states per segment with :func:`~torch_gvimp.judge.trajectory.gp_interpolate`)."""
        qs = np.asarray(qs, dtype=np.float64)
        if qs.ndim != 2 or qs.shape[1] != self.dof:
            raise ValueError(f"qs must be (T, {self.dof}), got shape {qs.shape}")
        env = slf = lim = True
        d_env = d_self = math.inf
        viol, first = 0.0, -1
        for t, q in enumerate(qs):
            v = self.check(q, distances)
            env, slf = env and v.env_clear, slf and v.self_clear
            d_env, d_self = np.fmin(d_env, v.min_env_distance), np.fmin(d_self, v.min_self_distance)
            viol = max(viol, v.limit_violation)
            if not v.ok and first < 0:
                first = t
        lim = viol <= self.limit_tol
        if not distances:            # minima of what was measured: contact depths only
            d_env, d_self = (d if d <= 0 else math.nan for d in (d_env, d_self))
        return PathVerdict(env, slf, lim, env and slf and lim, float(d_env), float(d_self), viol, first, len(qs))

    # -----------------------------------------------------------------------------------------
    def adjacent_pairs(self) -> set:
        """Pairs of geometry-carrying links joined by a joint, where links without geometry in
        between are passed through (a link's geometric parent is its nearest ancestor with
        geometry)."""
        parent = {j.child: j.parent for j in self.urdf.robot.joints}
        has_geom = set(self.links)
        out = set()
        for link in self.links:
            p = parent.get(link)
            while p is not None and p not in has_geom:
                p = parent.get(p)
            if p is not None:
                out.add(frozenset((link, p)))
        return out

    def compute_skipped_pairs(self, samples: int = 2000, seed: int = 0) -> tuple[set, set]:
        """(skipped, always colliding): the self-collision pairs to skip, computed as MoveIt's setup
        assistant does, with this judge's own geometry. Skipped are adjacent links
        (:meth:`adjacent_pairs`), pairs in collision at every one of ``samples`` configurations drawn
        uniformly inside the joint limits (continuous joints in [−π, π]; "always colliding", also
        returned apart) and pairs in collision at none of them ("never")."""
        rng = np.random.default_rng(seed)
        lo = np.where(np.isfinite(self.lower), self.lower, -math.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, math.pi)
        pairs = [(a, b) for i, a in enumerate(self.links) for b in self.links[i + 1:]]
        hits = dict.fromkeys(pairs, 0)
        req = fcl.CollisionRequest()
        for _ in range(samples):
            self._place(rng.uniform(lo, hi))
            for a, b in pairs:
                if any(fcl.collide(self._objects[i], self._objects[j], req, fcl.CollisionResult())
                       for i in self._link_objects[a] for j in self._link_objects[b]):
                    hits[(a, b)] += 1
        always = {frozenset(p) for p, h in hits.items() if h == samples}
        never = {frozenset(p) for p, h in hits.items() if h == 0}
        return self.adjacent_pairs() | always | never, always
