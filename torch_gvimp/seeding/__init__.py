"""Global seeds for hard scenes: a batched RRT-Connect on the planner's own sphere model.

When no local seed (straight line, GP-bridge perturbations, via-points) leads GVI-MP out of the
obstacles, a sampling planner finds the way: :func:`rrt_connect` on :func:`sphere_validity`,
shortened by :func:`shortcut` and turned into GVI initial means by :func:`path_to_mean`;
:func:`global_seed_means` does all of it for a :class:`~torch_gvimp.Problem`.
"""
from .means import global_seed_means, path_to_mean, seed_settings
from .rrt import discretise_edges, edge_configurations, edges_valid, path_length, rrt_connect, shortcut
from .validity import SphereValidity, self_collision_of, sphere_validity

__all__ = ["global_seed_means", "path_to_mean", "seed_settings", "discretise_edges", "edge_configurations",
           "edges_valid", "path_length", "rrt_connect", "shortcut", "SphereValidity", "self_collision_of",
           "sphere_validity"]
