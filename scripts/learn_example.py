"""Learn planner parameters from demonstrations through the differentiable GVI-MP layer.

Two small, real end-to-end examples (2-D point robot, 41 × 41 SDF grids of random boxes):

* ``--mode weights`` (default): demonstrations come from a "teacher" planner that keeps a wide
  berth (σ_obs = 0.004, ε = 0.9); a student starting from σ_obs = 0.05, ε = 0.2 learns log σ_obs
  (the obstacle-cost weight 1/σ_obs) and log ε by gradient descent on the squared distance between
  its planned means and the demonstrations, through the unrolled natural-gradient iterations.
* ``--mode net``: the teacher avoids a region that is not in the (empty) maps, a hidden Gaussian
  cost bump; the student learns a cost network ψ_θ(q) = 20·softplus(MLP_θ(q)), a custom factor
  (:class:`torch_gvimp.learn.CallableFactor`), from its demonstrations.

Both print the training loss and held-out loss, and save a figure (loss curve; a held-out
problem's demonstration and the student's plan before and after training).

    python scripts/learn_example.py                    # ~1 min on 2 CPU cores
    python scripts/learn_example.py --mode net --steps 60 --out learn_net.png
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
import torch

import torch_gvimp as tg
from torch_gvimp.learn import CallableFactor, GVIPlanLayer

ORIGIN, CELL, SHAPE = (-5.0, -5.0), 0.25, (41, 41)
BUMP, BUMP_WIDTH = (0.0, 0.5), 1.0


def random_maps(k: int, rng: np.random.Generator, boxes: bool = True):
    """k maps of 1–2 boxes near the middle (or empty ones), with a start on the left and a goal on
    the right."""
    values, starts, goals = [], [], []
    for _ in range(k):
        if boxes:
            m = int(rng.integers(1, 3))
            centers = np.stack([rng.uniform(-1.5, 1.5, m), rng.uniform(-1.5, 1.5, m)], 1)
            sizes = rng.uniform(1.0, 2.2, (m, 2))
            values.append(tg.SDFGrid.from_boxes(centers, sizes, origin=ORIGIN, shape=SHAPE, cell_size=CELL).values)
        else:
            values.append(torch.full(SHAPE, 10.0, dtype=torch.float64))
        starts.append([-4.2, rng.uniform(-1.5, 1.5)])
        goals.append([4.2, rng.uniform(-1.5, 1.5)])
    f64 = torch.float64
    return torch.stack(values), torch.tensor(starts, dtype=f64), torch.tensor(goals, dtype=f64)


def planner(iterations: int):
    return tg.GVIPlanner(temperature=1.0, high_temperature=None, iterations=iterations, step_size=0.5,
                         quadrature=tg.GaussHermite(3))


def hidden_bump(q):
    """The teacher's cost of a region absent from the map: a Gaussian bump at (0, 0.5)."""
    c = torch.tensor(BUMP, dtype=q.dtype, device=q.device)
    return 60.0 * torch.exp(-(q - c).square().sum(-1) / (2 * BUMP_WIDTH ** 2))


class CostNet(torch.nn.Module):
    """ψ_θ(q) = softplus(MLP_θ(q)) ≥ 0, with the last layer started at zero (ψ = log 2, flat)."""

    def __init__(self, hidden: int = 32):
        super().__init__()
        self.mlp = torch.nn.Sequential(torch.nn.Linear(2, hidden), torch.nn.Tanh(), torch.nn.Linear(hidden, hidden),
                                       torch.nn.Tanh(), torch.nn.Linear(hidden, 1))
        torch.nn.init.zeros_(self.mlp[-1].weight)
        torch.nn.init.zeros_(self.mlp[-1].bias)

    def forward(self, q):
        return 20.0 * torch.nn.functional.softplus(self.mlp(q / 5.0)).squeeze(-1)


def build(mode: str, iterations: int, n_states: int):
    robot = tg.PointRobot(dim=2, radius=0.4)
    kw = dict(origin=ORIGIN, cell_size=CELL, n_states=n_states, total_time=2.0)
    if mode == "weights":
        teacher = GVIPlanLayer(robot, planner(iterations), sigma_obs=0.004, epsilon=0.9, **kw)
        student = GVIPlanLayer(robot, planner(iterations), sigma_obs=0.05, epsilon=0.2,
                               learn=("sigma_obs", "epsilon"), **kw)
    else:
        bump = CallableFactor(hidden_bump, dof=2, on="q", name="hidden")
        teacher = GVIPlanLayer(robot, planner(iterations), sigma_obs=0.01, epsilon=0.5, extra_factors=[bump], **kw)
        net = CostNet().double()
        cost = CallableFactor(net, dof=2, on="q", name="learned")
        student = GVIPlanLayer(robot, planner(iterations), sigma_obs=0.01, epsilon=0.5, extra_factors=[cost], **kw)
    return teacher, student


def loss_of(result, demos):
    return (result.mean[..., :2] - demos).square().sum(-1).mean()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=("weights", "net"), default="weights")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--train", type=int, default=6, help="demonstrations (problems) to train on")
    ap.add_argument("--test", type=int, default=4, help="held-out problems")
    ap.add_argument("--iterations", type=int, default=8, help="unrolled GVI iterations")
    ap.add_argument("--n-states", type=int, default=10)
    ap.add_argument("--lr", type=float, default=None, help="Adam step (default 0.1 weights, 0.01 net)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default="learn_example.png", help="figure path ('' for none)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)

    teacher, student = build(args.mode, args.iterations, args.n_states)
    train = random_maps(args.train, rng, boxes=args.mode == "weights")
    test = random_maps(args.test, rng, boxes=args.mode == "weights")
    with torch.no_grad():
        demos_train = teacher(*train[1:], train[0]).mean[..., :2]
        demos_test = teacher(*test[1:], test[0]).mean[..., :2]
        before = student(test[1][:1], test[2][:1], test[0][:1]).mean[0, :, :2].clone()

    lr = args.lr if args.lr is not None else (0.1 if args.mode == "weights" else 0.01)
    opt = torch.optim.Adam(student.parameters(), lr=lr)
    history, held_out = [], []
    t0 = time.perf_counter()
    for step in range(args.steps):
        opt.zero_grad()
        loss = loss_of(student(train[1], train[2], train[0]), demos_train)
        loss.backward()
        bad = [n for n, p in student.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
        if bad:
            print(f"non-finite gradient for {bad} at step {step}", file=sys.stderr)
            return 1
        opt.step()
        history.append(loss.item())
        if step % 5 == 0 or step == args.steps - 1:
            with torch.no_grad():
                held_out.append((step, loss_of(student(test[1], test[2], test[0]), demos_test).item()))
            extra = ""
            if args.mode == "weights":
                extra = (f"  sigma_obs {student.value('sigma_obs').item():.4f} (teacher 0.004)  "
                         f"epsilon {student.value('epsilon').item():.3f} (teacher 0.9)")
            print(f"step {step:3d}  train loss {history[-1]:.5f}  held-out {held_out[-1][1]:.5f}{extra}")
    wall = time.perf_counter() - t0
    with torch.no_grad():
        after = student(test[1][:1], test[2][:1], test[0][:1]).mean[0, :, :2]
    print(f"{args.steps} steps in {wall:.1f} s; train loss {history[0]:.5f} -> {history[-1]:.5f} "
          f"({100 * (1 - history[-1] / history[0]):.1f} % lower); held-out {held_out[0][1]:.5f} -> {held_out[-1][1]:.5f}")

    if args.out:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a0, a1) = plt.subplots(1, 2, figsize=(10, 4.2))
        a0.semilogy(history, label="train")
        a0.semilogy([s for s, _ in held_out], [v for _, v in held_out], "o-", label="held-out")
        a0.set_xlabel("Adam step")
        a0.set_ylabel("mean squared distance to the demonstrations (m²)")
        a0.set_title(f"GVIPlanLayer, mode '{args.mode}'")
        a0.legend()
        vals = test[0][0].numpy()
        lo = np.array(ORIGIN)
        hi = lo + CELL * (np.array(SHAPE) - 1)
        a1.contourf(np.linspace(lo[0], hi[0], SHAPE[0]), np.linspace(lo[1], hi[1], SHAPE[1]), vals.T, levels=[-10, 0],
                    colors=["0.6"])
        if args.mode == "net":
            a1.add_patch(plt.Circle(BUMP, BUMP_WIDTH, fill=False, ls=":", color="k", label="hidden cost (teacher)"))
        for traj, style, label in ((demos_test[0], "k-o", "demonstration"), (before, "C1--", "student before"),
                                   (after, "C0-s", "student after")):
            t = traj.numpy()
            a1.plot(t[:, 0], t[:, 1], style, ms=3, label=label)
        a1.set_aspect("equal")
        a1.set_xlim(lo[0], hi[0])
        a1.set_ylim(lo[1], hi[1])
        a1.set_title("held-out problem")
        a1.legend(fontsize=8, loc="upper left")
        fig.tight_layout()
        fig.savefig(args.out, dpi=110)
        print(f"figure: {args.out}")
    return 0 if history[-1] < history[0] and all(math.isfinite(h) for h in history) else 1


if __name__ == "__main__":
    sys.exit(main())
