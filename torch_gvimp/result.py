"""The result of a plan: a Gaussian over trajectories per batch element, and the typed report of a
multi-stage plan.

This module sits below both solvers (``gvi/`` and ``gpmp2/`` build a :class:`PlanResult`), so
neither imports the other. :class:`PlanReport` is what
:func:`torch_gvimp.defaults.plan_with_defaults` says beyond tensors: the plan it hands out, the
planner's own check of every seed (:class:`OwnCheck`), the stages that ran (:class:`Stage`) and
the strategy. It is saved with a result (``PlanReport.to_dict``, format :data:`REPORT_FORMAT`) and
read back from that dict or from the layout of results saved before it existed
(:meth:`PlanReport.from_dict`).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch

from .linalg import BlockTridiag

__all__ = ["PlanResult", "PlanReport", "OwnCheck", "Stage", "REPORT_FORMAT"]

#: version of :meth:`PlanReport.to_dict`; 0 is the layout of results saved before the report
#: (the same keys, loose in ``settings``).
REPORT_FORMAT = 1


@dataclass(frozen=True)
class OwnCheck:
    """The planner's own verdict on one mean (see :func:`torch_gvimp.defaults.own_check`).

    Attributes:
        clearance: smallest sdf(c_j) − r_j over the checked states (negative: penetration).
        limit_violation: largest joint-limit violation (rad), 0 inside the limits.
        self_clearance: smallest distance between sphere pairs of the robot's self-collision
            factor, None when the problem has none.
        passed: whether the mean passed (clearance above the margin, violation within the
            tolerance, and self_clearance ≥ 0 where there is one).
    """

    clearance: float
    limit_violation: float
    self_clearance: float | None
    passed: bool


@dataclass(frozen=True)
class Stage:
    """One stage of a multi-stage plan: ``stage`` ("plan 0", "polish 0", "plan 1", …, "map
    rescue"), the result ``rows`` [first, last) it produced (empty when its candidates were
    dropped for an earlier stage's, as a "global path" or "map path" that fails the own check, and
    always for the search stages "map" and "global search", :data:`torch_gvimp.defaults.SEARCH_STAGES`),
    its ``iterations``, ``seconds`` and how many of its seeds ``passed`` the own check."""

    stage: str
    rows: tuple
    iterations: int
    seconds: float
    passed: int


@dataclass(frozen=True)
class PlanReport:
    """What a multi-stage plan reports beyond tensors.

    Attributes:
        best_index: the row of the result handed out as the plan.
        passed: whether that row passed the own check.
        checks: one :class:`OwnCheck` per row of the result.
        stages: the :class:`Stage` objects that ran, in order.
        strategy: the :class:`~torch_gvimp.defaults.Strategy` fields the plan ran with (a dict).
        boundary_clear: False when the start or the goal itself collides (then no plan can pass).
    """

    best_index: int
    passed: bool
    checks: tuple
    stages: tuple
    strategy: dict = field(default_factory=dict)
    boundary_clear: bool = True

    def column(self, name: str) -> list:
        """One field of every :class:`OwnCheck`, in row order (e.g. ``column("clearance")``)."""
        return [getattr(c, name) for c in self.checks]

    def stage_of(self, row: int) -> Stage | None:
        """The stage that produced result row ``row`` (None if none did): the last one whose rows
        hold it (a polish replaces its round's plan in the same rows)."""
        return next((s for s in reversed(self.stages) if s.rows[0] <= row < s.rows[1]), None)

    def to_dict(self) -> dict:
        """JSON-ready dict (format :data:`REPORT_FORMAT`): per-row lists under ``own_check``."""
        return {"format": REPORT_FORMAT, "best_index": self.best_index, "passed": self.passed,
                "own_check": {k: self.column(k) for k in ("clearance", "limit_violation", "self_clearance", "passed")},
                "stages": [dict(asdict(s), rows=list(s.rows)) for s in self.stages],
                "strategy": dict(self.strategy), "boundary_clear": self.boundary_clear}

    @classmethod
    def from_dict(cls, d: dict | None) -> "PlanReport | None":
        """A report from :meth:`to_dict`'s dict, or from the ``settings`` of a result saved before
        reports existed (format 0: the same keys without ``format`` and ``self_clearance``);
        None when ``d`` holds no report."""
        if not isinstance(d, dict) or "best_index" not in d or "own_check" not in d:
            return None
        fmt = int(d.get("format", 0))
        if fmt > REPORT_FORMAT:
            raise ValueError(f"plan report format {fmt} is newer than this torch_gvimp reads ({REPORT_FORMAT}); "
                             "upgrade torch_gvimp")
        own = d["own_check"]
        n = len(own["passed"])
        selfc = own.get("self_clearance") or [None] * n
        checks = tuple(OwnCheck(float(c), float(v), None if s is None else float(s), bool(p))
                       for c, v, s, p in zip(own["clearance"], own["limit_violation"], selfc, own["passed"]))
        stages = tuple(Stage(str(s["stage"]), tuple(int(r) for r in s["rows"]), int(s["iterations"]),
                             float(s["seconds"]), int(s["passed"])) for s in d.get("stages", []))
        return cls(int(d["best_index"]), bool(d["passed"]), checks, stages, dict(d.get("strategy") or {}),
                   bool(d.get("boundary_clear", True)))


@dataclass
class PlanResult:
    """Outcome of :meth:`GVIPlanner.solve` (or :meth:`GPMP2.solve`, with ``precision`` from the
    Gauss–Newton Hessian).

    Attributes:
        mean: (B, N, D) μ.
        precision: BlockTridiag Λ with (B, N, D, D) blocks.
        marginal_covariances: (B, N, D, D) Σ[i, i].
        costs: dict of (B,) tensors at the final temperature (prior, collision, entropy, total).
        history: dict name → (K+1, B) tensor: the cost parts after each iteration (row 0 is the
            initialisation), plus ``temperature`` and ``step`` (accepted step size, 0 if none).
        converged: (B,) bool; iterations: iterations run; wall_time: seconds.
        problem: the :class:`~torch_gvimp.Problem` solved.
        settings: the solver's settings (plain data; ``spec``, the problem description, when
            the plan came from a problem file).
        report: the :class:`PlanReport` of a multi-stage plan
            (:func:`torch_gvimp.defaults.plan_with_defaults`), else None.
    """

    mean: torch.Tensor
    precision: BlockTridiag
    marginal_covariances: torch.Tensor
    costs: dict
    history: dict
    converged: torch.Tensor
    iterations: int
    problem: object = field(repr=False)
    temperature: float = 1.0
    wall_time: float = 0.0
    settings: dict = field(default_factory=dict)
    cov_lower: torch.Tensor | None = field(default=None, repr=False)
    report: PlanReport | None = field(default=None, repr=False)

    @property
    def batch_size(self) -> int:
        return self.mean.shape[0]

    @property
    def clearance(self) -> torch.Tensor:
        """(B,) smallest sphere clearance sdf(c) − r of the mean over every interior support state
        and interpolated state; negative is the worst penetration."""
        with torch.no_grad():
            return self.problem.clearance(self.mean)

    @property
    def collision_free(self) -> torch.Tensor:
        """(B,) bool: the mean keeps every sphere of every interior support state (and
        interpolated state) at sdf(centre) ≥ radius, and, with self-collision on, every checked
        sphere pair apart (:meth:`~torch_gvimp.Problem.collision_free`)."""
        with torch.no_grad():
            return self.problem.collision_free(self.mean)

    @property
    def self_clearance(self) -> torch.Tensor:
        """(B,) smallest sphere-pair clearance of the mean (+inf with self-collision off)."""
        with torch.no_grad():
            return self.problem.self_clearance(self.mean)

    @property
    def penetration(self) -> torch.Tensor:
        """(B,) worst penetration depth max(0, −clearance) of the mean."""
        return torch.relu(-self.clearance)

    def sample(self, k: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """k trajectories from q = N(μ, Λ⁻¹) per element: (B, k, N, D)."""
        B, N, D = self.mean.shape
        eps = torch.randn(B, k, N, D, generator=generator, dtype=self.mean.dtype).to(self.mean.device)
        return self.mean.unsqueeze(1) + self.precision.factor().sample(eps)

    def index(self, b) -> "PlanResult":
        """The result restricted to batch elements b (int, slice or index tensor)."""
        if isinstance(b, int):
            b = slice(b, b + 1)
        return PlanResult(self.mean[b], self.precision.index(b), self.marginal_covariances[b],
                          {k: v[b] for k, v in self.costs.items()}, {k: v[:, b] for k, v in self.history.items()},
                          self.converged[b], self.iterations, self.problem, self.temperature, self.wall_time,
                          dict(self.settings), None if self.cov_lower is None else self.cov_lower[b])

    def best(self) -> int:
        """Index of the element with the lowest total objective (the paper's risk measure)."""
        return int(torch.argmin(self.costs["total"]).item())

    @property
    def best_index(self) -> int:
        """The plan handed out: ``report.best_index`` of a multi-stage plan, else :meth:`best`."""
        return self.report.best_index if self.report is not None else self.best()

    def trajectory(self, rate: float = 100.0, seed: int | None = None, samples: int = 0):
        """Plan ``seed`` (default: the one handed out) at ``rate`` Hz by GP interpolation: see
        :func:`torch_gvimp.trajectory.trajectory`."""
        from .trajectory import trajectory
        return trajectory(self, rate=rate, seed=seed, samples=samples)

    def __repr__(self):
        B, N, D = self.mean.shape
        cf = self.collision_free.tolist()
        tot = [round(float(t), 4) for t in self.costs["total"]]
        return f"PlanResult(B={B}, N={N}, D={D}, iterations={self.iterations}, total={tot}, collision_free={cf})"
