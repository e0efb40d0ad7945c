"""Which sphere pairs of a robot the self-collision factor checks.

Self-collision is checked between links that can touch. A link pair is skipped (as MoveIt's setup
assistant does, ``disable_collisions`` in an SRDF) when it is

* ``Adjacent``: the two links sit on one rigid body (joined by a chain of fixed joints), or on two
  bodies joined by one moving joint, or on two bodies whose joint chain passes only through bodies
  without collision spheres (such a body is removed from the graph and its neighbours become
  mutually adjacent, repeated until every body left has spheres). The spheres of neighbouring
  bodies overlap at the joint by construction; checking them would hold every joint straight.
* ``Never``: in none of ``samples`` configurations drawn uniformly inside the joint limits (a
  seeded generator, so the set is deterministic) do any two of their spheres come within
  ``margin`` of touching, ‖c_i − c_j‖ − r_i − r_j < margin;
* ``Always``: their spheres overlap, ‖c_i − c_j‖ < r_i + r_j, in at least ``always_fraction`` of
  the samples (MoveIt's 95 %): a sphere model that always overlaps cannot be planned out of; the
  pair is skipped, reported in :class:`SelfPairs` and warned about.

Every other pair of links with spheres is checked, with every sphere of one against every sphere
of the other: ``pairs_for(robot)`` gives these as a (P, 2) index tensor into the robot's spheres.

An SRDF (MoveIt's format) given instead is read for its ``<disable_collisions link1= link2=
reason=/>`` tags (other tags are ignored); the adjacent pairs are skipped in any case, since the
sphere model needs it whatever the SRDF lists. The computed set is saved in the same format
(:func:`save_srdf`): beside a sphere file ``spheres.yaml`` it is ``spheres.srdf``
(:func:`srdf_path_for`), which :func:`pairs_for` then reads instead of sampling again.

Why an SRDF file and not a section of the sphere YAML: the skipped pairs are MoveIt's own
description of the same fact, so the file can be exchanged with MoveIt both ways (an SRDF written
by its setup assistant is read as it is), and the sphere file keeps its one meaning (link → rows),
which the fitting code and older files rely on.
"""
from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import torch

__all__ = ["SelfPairs", "self_pairs", "pairs_for", "compute_pairs", "parse_srdf", "save_srdf", "srdf_path_for",
           "adjacent_link_pairs", "sphere_pairs", "supports_self_collision"]

#: random configurations of the "never"/"always" test (MoveIt's setup assistant samples 10⁴ by default)
DEFAULT_SAMPLES = 4000
#: generator seed of those configurations
DEFAULT_SEED = 0
#: a pair is "never" in contact when its spheres stay this much apart (m) in every sample; the
#: self-collision factor's default ε_self, so a skipped pair would never have switched its hinge on
DEFAULT_MARGIN = 0.03
#: a pair overlapping in at least this fraction of the samples is "always" in contact (MoveIt: 95 %)
DEFAULT_ALWAYS_FRACTION = 0.95


@dataclass(frozen=True)
class SelfPairs:
    """The self-collision pairs of a robot, and why the others are skipped.

    Attributes:
        pairs: (P, 2) int64 sphere indices (i < j) into the robot's spheres, the pairs checked.
        link_pairs: the link pairs checked, (link1, link2) in sphere order.
        disabled: (link1, link2, reason) of every skipped pair of links with spheres; reasons
            ``Adjacent``, ``Never``, ``Always``, or whatever an SRDF says.
        always: the link pairs skipped because their spheres always overlap (report them: the
            sphere model, or the limits, may be wrong there).
        source: "computed (samples, seed, margin)" or the SRDF path.
    """

    pairs: torch.Tensor
    link_pairs: tuple
    disabled: tuple
    always: tuple = ()
    source: str = ""
    extra: dict = field(default_factory=dict, compare=False)

    @property
    def num_pairs(self) -> int:
        """P, the number of sphere pairs checked."""
        return int(self.pairs.shape[0])


# ---------------------------------------------------------------------------------------------
# structure
# ---------------------------------------------------------------------------------------------

def _sphere_links(robot) -> list[str]:
    names = getattr(robot, "sphere_link_names", None)
    if names is None:
        raise ValueError(f"{type(robot).__name__} has no sphere_link_names: self-collision pairs need a robot "
                         "whose spheres belong to links (a URDFRobot)")
    return list(names)


def _joints(robot):
    """(parent, child, type) of every joint of the robot's URDF tree."""
    urdf = getattr(robot, "urdf", None)
    if urdf is None:
        raise ValueError(f"{type(robot).__name__} has no URDF (robot.urdf): self-collision pairs need the link tree")
    return [(j.parent, j.child, j.type) for j in urdf.robot.joints]


def _all_links(robot) -> list[str]:
    return [link.name for link in robot.urdf.robot.links]


def supports_self_collision(robot) -> bool:
    """True for a robot whose spheres belong to links of a URDF tree, on more than one link."""
    names = getattr(robot, "sphere_link_names", None)
    return getattr(robot, "urdf", None) is not None and names is not None and len(set(names)) > 1


def adjacent_link_pairs(robot) -> set[frozenset]:
    """Pairs of links with spheres that are adjacent (see the module docstring), as frozensets.

    Links joined by fixed joints form one rigid body (union-find over the fixed joints); bodies
    joined by a moving joint are neighbours; a body without spheres is removed and its neighbours
    are joined to each other, until every body left carries spheres."""
    joints = _joints(robot)
    links = _all_links(robot)
    root = {l: l for l in links}

    def find(a):
        while root[a] != a:
            root[a] = root[root[a]]
            a = root[a]
        return a
    for parent, child, jtype in joints:
        if jtype == "fixed":
            root[find(child)] = find(parent)
    body = {l: find(l) for l in links}
    nbrs: dict[str, set[str]] = {b: set() for b in set(body.values())}
    for parent, child, jtype in joints:
        a, b = body[parent], body[child]
        if jtype != "fixed" and a != b:
            nbrs[a].add(b)
            nbrs[b].add(a)
    with_spheres = {body[l] for l in _sphere_links(robot)}
    for b in sorted(set(nbrs) - with_spheres):        # removing in any order gives the same closure
        around = nbrs.pop(b)
        for x in around:
            nbrs[x].discard(b)
            nbrs[x] |= around - {x}
    members: dict[str, list[str]] = {}
    for l in dict.fromkeys(_sphere_links(robot)):
        members.setdefault(body[l], []).append(l)
    adj = set()
    for b, ls in members.items():
        for i, a in enumerate(ls):                     # one rigid body
            for c in ls[i + 1:]:
                adj.add(frozenset((a, c)))
        for nb in nbrs.get(b, ()):                     # neighbouring bodies
            for a in ls:
                for c in members.get(nb, ()):
                    adj.add(frozenset((a, c)))
    return adj


#: a sphere overlapping another link's spheres in at least this share of random configurations is
#: not checked against that link (:func:`sphere_pairs`)
SPHERE_ALWAYS_FRACTION = 0.5
#: random configurations of that test (seeded, cached per robot)
SPHERE_ALWAYS_SAMPLES = 1000


def _sphere_overlap_fraction(robot, a: str, b: str, index: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """(share of random configurations in which each sphere of link a overlaps some sphere of link
    b (|a|,), the same for b against a (|b|,)), on SPHERE_ALWAYS_SAMPLES seeded samples."""
    cache = robot.__dict__.setdefault("_sphere_overlap_cache", {})
    if "centers" not in cache:
        q = _sample_configurations(robot, SPHERE_ALWAYS_SAMPLES, DEFAULT_SEED)
        with torch.no_grad():
            cache["centers"] = robot.sphere_centers(q).to(torch.float64)
            cache["radii"] = robot.sphere_radii(q).to(torch.float64)
    key = (a, b)
    if key not in cache:
        c, r = cache["centers"], cache["radii"]
        ia, ib = index[a], index[b]
        gap = torch.cdist(c[:, ia], c[:, ib]) - r[ia][:, None] - r[ib][None, :]          # (samples, |a|, |b|)
        hit = gap < 0
        cache[key] = (hit.any(2).to(torch.float64).mean(0), hit.any(1).to(torch.float64).mean(0))
    return cache[key]


def sphere_pairs(robot, link_pairs: Iterable[Sequence[str]], always_fraction: float | None = SPHERE_ALWAYS_FRACTION
                 ) -> torch.Tensor:
    """(P, 2) int64: every sphere of one link against every sphere of the other, for each link
    pair, sorted (i < j, then lexicographically).

    MoveIt's "Always" rule at the level of spheres (``always_fraction``, None: off): a sphere that
    overlaps the other link's spheres in at least that share of random configurations is not
    checked against that link. Where two links pass within a centimetre or two of each other, a
    fitted sphere bulging past its link overlaps the other link in most configurations, which
    would forbid most of the arm's range: the UR5's shoulder-end sphere of the upper arm lies on
    the shoulder-lift axis above the base plate and overlaps the base's spheres in 70 % of them,
    while on the meshes the two links touch in 3 % (the tube of the upper arm swinging down past
    the base, which the tube's own spheres still check)."""
    names = _sphere_links(robot)
    index: dict[str, list[int]] = {}
    for k, l in enumerate(names):
        index.setdefault(l, []).append(k)
    link_pairs = [tuple(p) for p in link_pairs]
    dropped: set = set()
    if always_fraction is not None:
        for a, b in link_pairs:
            fa, fb = _sphere_overlap_fraction(robot, a, b, index)
            dropped |= {(index[a][k], b) for k in torch.nonzero(fa >= always_fraction).flatten().tolist()}
            dropped |= {(index[b][k], a) for k in torch.nonzero(fb >= always_fraction).flatten().tolist()}
    rows = []
    for a, b in link_pairs:
        for i in index[a]:
            for j in index[b]:
                if (i, b) not in dropped and (j, a) not in dropped:
                    rows.append((min(i, j), max(i, j)))
    if not rows:
        return torch.zeros(0, 2, dtype=torch.int64)
    return torch.tensor(sorted(set(rows)), dtype=torch.int64)


def _candidate_link_pairs(robot) -> list[tuple[str, str]]:
    """All pairs of distinct links with spheres, in sphere order."""
    ls = list(dict.fromkeys(_sphere_links(robot)))
    return [(ls[i], ls[j]) for i in range(len(ls)) for j in range(i + 1, len(ls))]


# ---------------------------------------------------------------------------------------------
# sampling (MoveIt's "never" and "always")
# ---------------------------------------------------------------------------------------------

def _sample_configurations(robot, samples: int, seed: int) -> torch.Tensor:
    """(samples, n) float64 uniform inside the joint limits ([−π, π] where a joint is unlimited)."""
    n = robot.dof
    limits = getattr(robot, "joint_limits", None)
    if limits is None:
        lo, hi = torch.full((n,), -math.pi, dtype=torch.float64), torch.full((n,), math.pi, dtype=torch.float64)
    else:
        lo, hi = (torch.as_tensor(t, dtype=torch.float64).clone() for t in limits)
        lo = torch.where(torch.isfinite(lo), lo, torch.full_like(lo, -math.pi))
        hi = torch.where(torch.isfinite(hi), hi, torch.full_like(hi, math.pi))
    gen = torch.Generator().manual_seed(int(seed))
    u = torch.rand(samples, n, generator=gen, dtype=torch.float64)
    return lo + u * (hi - lo)


def compute_pairs(robot, samples: int = DEFAULT_SAMPLES, seed: int = DEFAULT_SEED, margin: float = DEFAULT_MARGIN,
                  always_fraction: float = DEFAULT_ALWAYS_FRACTION, warn: bool = True, batch: int = 512) -> SelfPairs:
    """The self-collision pairs of a robot, computed as MoveIt's setup assistant does (module docstring).

    Args:
        robot: a :class:`~torch_gvimp.URDFRobot` (spheres on links, a URDF tree).
        samples: random configurations inside the joint limits (seeded: the result is deterministic).
        seed: their generator seed.
        margin: a link pair whose spheres keep ‖c_i − c_j‖ − r_i − r_j ≥ margin in every sample is
            skipped as ``Never``.
        always_fraction: a link pair whose spheres overlap in at least this fraction of the samples is
            skipped as ``Always`` (and warned about when ``warn``).
        batch: configurations per FK call.

    Returns:
        :class:`SelfPairs`.
    """
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
    if not (margin >= 0 and math.isfinite(margin)):
        raise ValueError(f"margin must be a finite distance >= 0, got {margin!r}")
    if not 0 < always_fraction <= 1:
        raise ValueError(f"always_fraction must be in (0, 1], got {always_fraction!r}")
    adjacent = adjacent_link_pairs(robot)
    disabled = []
    cands = []
    for a, b in _candidate_link_pairs(robot):
        if frozenset((a, b)) in adjacent:
            disabled.append((a, b, "Adjacent"))
        else:
            cands.append((a, b))
    always, checked = [], []
    if cands:
        names = _sphere_links(robot)
        idx = {l: [k for k, m in enumerate(names) if m == l] for l in set(names)}
        # sphere pairs of every candidate link pair, and which candidate each belongs to
        ii, jj, owner = [], [], []
        for c, (a, b) in enumerate(cands):
            for i in idx[a]:
                for j in idx[b]:
                    ii.append(i)
                    jj.append(j)
                    owner.append(c)
        ii, jj = torch.tensor(ii), torch.tensor(jj)
        owner = torch.tensor(owner)
        q = _sample_configurations(robot, samples, seed)
        r = robot.sphere_radii(q)
        rsum = r[ii] + r[jj]
        closest = torch.full((len(cands),), math.inf, dtype=torch.float64)
        hits = torch.zeros(len(cands), dtype=torch.float64)
        with torch.no_grad():
            for s in range(0, samples, batch):
                c = robot.sphere_centers(q[s:s + batch])                       # (b, S, d)
                gap = (c[:, ii] - c[:, jj]).norm(dim=-1) - rsum                 # (b, Pc)
                per = torch.full((gap.shape[0], len(cands)), math.inf, dtype=gap.dtype)
                per = per.scatter_reduce(1, owner.expand_as(gap), gap, reduce="amin")   # (b, C)
                closest = torch.minimum(closest, per.amin(0))
                hits += (per < 0).sum(0).to(hits.dtype)
        frac = hits / samples
        for c, (a, b) in enumerate(cands):
            if frac[c] >= always_fraction:
                always.append((a, b))
                disabled.append((a, b, "Always"))
            elif closest[c] >= margin:
                disabled.append((a, b, "Never"))
            else:
                checked.append((a, b))
    if always and warn:
        warnings.warn(f"self-collision: the spheres of link pair(s) {always} overlap in at least "
                      f"{100 * always_fraction:g} % of {samples} random configurations; these pairs are not "
                      "checked (check the sphere model)", stacklevel=2)
    return SelfPairs(pairs=sphere_pairs(robot, checked), link_pairs=tuple(checked), disabled=tuple(disabled),
                     always=tuple(always), source=f"computed (samples={samples}, seed={seed}, margin={margin:g})")


# ---------------------------------------------------------------------------------------------
# SRDF
# ---------------------------------------------------------------------------------------------

def parse_srdf(path: str | Path, robot=None) -> list[tuple[str, str, str]]:
    """The ``<disable_collisions link1= link2= reason=/>`` entries of an SRDF (MoveIt's format):
    list of (link1, link2, reason); every other tag is ignored. With ``robot``, a link that is not a
    link of its URDF raises a ValueError naming it and the known links."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"SRDF file not found: {path}")
    try:
        root = ET.fromstring(path.read_bytes())
    except ET.ParseError as err:
        raise ValueError(f"SRDF file {path} is not valid XML: {err}") from None
    if root.tag != "robot":
        raise ValueError(f"SRDF file {path}: root element is <{root.tag}>, expected <robot>")
    out = []
    for k, el in enumerate(root.iter("disable_collisions")):
        a, b = el.get("link1"), el.get("link2")
        if not a or not b:
            raise ValueError(f"SRDF file {path}: <disable_collisions> number {k + 1} needs both link1= and link2=, "
                             f"got {dict(el.attrib)}")
        out.append((a, b, el.get("reason", "")))
    if robot is not None:
        known = set(_all_links(robot))
        unknown = sorted({l for a, b, _ in out for l in (a, b)} - known)
        if unknown:
            raise ValueError(f"SRDF file {path} names link(s) {unknown} that are not links of the robot's URDF; "
                             f"its links are: {sorted(known)}")
    return out


def save_srdf(path: str | Path, pairs: SelfPairs, robot_name: str = "robot") -> Path:
    """Write the skipped link pairs of ``pairs`` as an SRDF (``disable_collisions`` tags, MoveIt's
    format); :func:`parse_srdf` reads them back in the same order."""
    path = Path(path)
    root = ET.Element("robot", name=robot_name)
    root.append(ET.Comment(f" self-collision pairs skipped by torch_gvimp, {pairs.source}; "
                           f"{len(pairs.link_pairs)} link pair(s) checked "))
    for a, b, reason in pairs.disabled:
        ET.SubElement(root, "disable_collisions", link1=a, link2=b, reason=reason)
    ET.indent(root)
    path.write_text('<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n", encoding="utf-8")
    return path


def srdf_path_for(sphere_file: str | Path) -> Path:
    """Where the skipped pairs of a sphere file are saved: ``spheres.yaml`` → ``spheres.srdf``."""
    return Path(sphere_file).with_suffix(".srdf")


def _from_srdf(robot, path) -> SelfPairs:
    """:class:`SelfPairs` of ``robot`` from the SRDF at ``path``, read once per robot object and
    file version (path and modification time), then cached on the robot."""
    p = Path(path)
    try:
        stamp = p.stat().st_mtime_ns
    except OSError:
        stamp = None
    cache = robot.__dict__.setdefault("_srdf_pairs_cache", {})
    key = (str(p), stamp)
    if stamp is None or key not in cache:
        cache[key] = _read_srdf_pairs(robot, p)
    return cache[key]


def _read_srdf_pairs(robot, path) -> SelfPairs:
    entries = parse_srdf(path, robot)
    skip = {frozenset((a, b)): reason for a, b, reason in entries}
    adjacent = adjacent_link_pairs(robot)
    checked, disabled = [], []
    for a, b in _candidate_link_pairs(robot):
        key = frozenset((a, b))
        if key in skip:
            disabled.append((a, b, skip[key]))
        elif key in adjacent:
            disabled.append((a, b, "Adjacent"))
        else:
            checked.append((a, b))
    always = tuple((a, b) for a, b, reason in disabled if reason == "Always")
    return SelfPairs(pairs=sphere_pairs(robot, checked), link_pairs=tuple(checked), disabled=tuple(disabled),
                     always=always, source=str(path))


def self_pairs(robot, srdf=None, **compute_kw) -> SelfPairs:
    """:class:`SelfPairs` of a robot: from ``srdf`` when given; else from the robot's own SRDF
    (``robot.srdf_file``, set for the shipped arms by :func:`torch_gvimp.robots.load`); else from
    the SRDF beside the robot's sphere file (``robot.sphere_file``, :func:`srdf_path_for`) when that exists; else computed by
    :func:`compute_pairs` (once per robot object and settings, then cached on it)."""
    if srdf is not None:
        return _from_srdf(robot, srdf)
    shipped = getattr(robot, "srdf_file", None)   # a shipped arm's own SRDF (robots/registry.py)
    if shipped is not None and not compute_kw:
        return _from_srdf(robot, shipped)
    sphere_file = getattr(robot, "sphere_file", None)
    if sphere_file is not None and not compute_kw and srdf_path_for(sphere_file).is_file():
        return _from_srdf(robot, srdf_path_for(sphere_file))
    cache = robot.__dict__.setdefault("_self_pairs_cache", {})
    key = tuple(sorted(compute_kw.items()))
    if key not in cache:
        cache[key] = compute_pairs(robot, **compute_kw)
    return cache[key]


def pairs_for(robot, srdf=None, **compute_kw) -> torch.Tensor:
    """(P, 2) int64 sphere index pairs (i < j) the self-collision factor checks (see :func:`self_pairs`).

    Example:
        >>> import torch_gvimp as tg
        >>> from torch_gvimp.robots.self_pairs import pairs_for
        >>> p = pairs_for(tg.robots.load("wam"))
        >>> p.shape[1], bool((p[:, 0] < p[:, 1]).all())
        (2, True)
    """
    return self_pairs(robot, srdf, **compute_kw).pairs
