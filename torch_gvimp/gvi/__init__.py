"""The Gaussian state, the natural-gradient step, line search and temperature schedule."""
from .evaluate import Evaluation, evaluate, natural_gradient, objective
from .planner import GVIPlanner, bridge_samples, default_quadrature, initial_means
from .result import PlanResult

__all__ = ["Evaluation", "GVIPlanner", "PlanResult", "bridge_samples", "default_quadrature", "evaluate",
           "initial_means", "natural_gradient", "objective"]
