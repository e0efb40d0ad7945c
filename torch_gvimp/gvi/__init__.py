"""The Gaussian state, the natural-gradient step, line search and temperature schedule."""
from ..result import PlanResult
from .evaluate import Evaluation, evaluate, natural_gradient, objective
from .planner import GVIPlanner

__all__ = ["Evaluation", "GVIPlanner", "PlanResult", "evaluate", "natural_gradient", "objective"]
