"""The ``view`` and ``export`` subcommands of ``torch-gvimp`` (hooked into :mod:`torch_gvimp.cli`).

    torch-gvimp view RESULT.npz [--port P] [--host H] [--samples K] [--snapshot out.png]
    torch-gvimp export RESULT.npz --out traj.csv|traj.json|traj.yaml [--rate HZ] [--samples K] [--seed S]

Bad input raises ValueError / FileNotFoundError / OSError, which :func:`torch_gvimp.cli.main` turns
into one line on stderr and exit status 2. Importing this module is cheap: viser is imported only
when ``view`` runs.
"""
from __future__ import annotations

import os
import sys
import warnings

__all__ = ["add_commands", "cmd_view", "cmd_export"]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080


def add_commands(sub, add_debug) -> None:
    """Add ``view`` and ``export`` to the subparsers ``sub``; ``add_debug(parser)`` adds --debug."""
    from ..trajectory import FORMATS
    v = sub.add_parser("view", help="open a saved result in a 3-D web viewer (viser)",
                       description="Serve a web page showing the scene, the robot, the animated mean plan, "
                                   "sampled plans, the end-effector's 0.997 ellipsoids, every ranked plan and the "
                                   "cost history. Binds 127.0.0.1 unless --host says otherwise; prints the URL.")
    v.add_argument("result", help="result .npz file (torch-gvimp plan --out)")
    v.add_argument("--host", default=DEFAULT_HOST, help=f"address to bind (default {DEFAULT_HOST}; 0.0.0.0 for all)")
    v.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"port to bind (default {DEFAULT_PORT}; 0 picks a free one)")
    v.add_argument("--samples", type=int, default=5, help="sampled trajectories shown at first (default 5; set in the page)")
    v.add_argument("--snapshot", metavar="OUT.png",
                   help="render one frame in headless Chromium, write it here and exit")
    v.add_argument("--time", type=float, default=None, help="plan time (s) shown at first (default: half way)")
    v.add_argument("--size", default="1280x800", help="snapshot size WIDTHxHEIGHT in pixels (default 1280x800)")
    add_debug(v)
    v.set_defaults(func=cmd_view)

    e = sub.add_parser("export", help="write a plan as a joint trajectory for a controller (csv, json, ROS yaml)",
                       description="Sample the plan handed out (or --seed S) at --rate Hz by GP interpolation "
                                   "and write times, positions, velocities and accelerations. The .yaml file is a "
                                   "ROS trajectory_msgs/JointTrajectory message (one more document per sample).")
    e.add_argument("result", help="result .npz file (torch-gvimp plan --out)")
    e.add_argument("--out", required=True, metavar="TRAJ" + "|".join(FORMATS[:3]),
                   help="output file; its extension picks the format")
    e.add_argument("--rate", type=float, default=100.0, help="samples per second (default 100)")
    e.add_argument("--samples", type=int, default=0, help="also write K trajectories drawn from the plan's Gaussian")
    e.add_argument("--seed", type=int, default=None, help="plan index to export (default: the plan handed out)")
    e.add_argument("--sample-seed", type=int, default=0, help="random seed of the drawn samples (default 0)")
    add_debug(e)
    e.set_defaults(func=cmd_export)


def _load(path):
    from ..io import load_result
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = load_result(path)
    for w in caught:
        print(f"torch-gvimp: warning: {' '.join(str(w.message).split())}", file=sys.stderr)
    if result.problem is None:
        raise ValueError(f"{path}: its problem could not be rebuilt (see the warning above), so the robot and time "
                         "step are unknown; restore the robot/scene files it names and try again")
    return result


def _check_out(flag, path, formats):
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"{flag}: the folder {folder} does not exist; create it or pick another path")
    if os.path.splitext(path)[1].lower() not in formats:
        raise ValueError(f"{flag}: cannot tell the format from {path!r}; end the name with {', '.join(formats)}")


def cmd_export(args) -> int:
    import torch
    from ..trajectory import FORMATS, trajectory
    _check_out("--out", args.out, FORMATS[:3] + FORMATS[3:])
    if not args.rate > 0:
        raise ValueError(f"--rate must be > 0 samples per second, got {args.rate:g}; e.g. --rate 100")
    if args.samples < 0:
        raise ValueError(f"--samples must be >= 0, got {args.samples}")
    result = _load(args.result)
    B = result.mean.shape[0]
    if args.seed is not None and not 0 <= args.seed < B:
        raise ValueError(f"--seed must be a plan index in 0 … {B - 1} ({args.result} holds {B} plan(s)), got {args.seed}")
    g = torch.Generator().manual_seed(args.sample_seed)
    tr = trajectory(result, rate=args.rate, seed=args.seed, samples=args.samples, generator=g)
    tr.save(args.out)
    extra = f" and {args.samples} sampled trajectories" if args.samples else ""
    print(f"Wrote {args.out}: plan {tr.seed}{extra}, {len(tr.times)} points over {tr.times[-1]:.3f} s at "
          f"{args.rate:g} Hz (support states included), joints {', '.join(tr.joint_names)}.")
    return 0


def _size(text):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size must be WIDTHxHEIGHT in pixels, e.g. 1280x800, got {text!r}") from None
    if not (64 <= w <= 4096 and 64 <= h <= 4096):
        raise ValueError(f"--size: width and height must be 64 … 4096 pixels, got {text!r}")
    return w, h


def cmd_view(args) -> int:
    from . import PlanViewer
    if args.samples < 0:
        raise ValueError(f"--samples must be >= 0, got {args.samples}")
    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port must be 0 … 65535, got {args.port}")
    size = _size(args.size)
    if args.snapshot is not None:
        _check_out("--snapshot", args.snapshot, (".png",))
    result = _load(args.result)
    viewer = PlanViewer(result, host=args.host, port=args.port, samples=args.samples, time=args.time)
    try:
        if args.snapshot is not None:
            viewer.snapshot(args.snapshot, width=size[0], height=size[1])
            print(f"Wrote {args.snapshot} ({size[0]}x{size[1]}) from {viewer.url}.")
            return 0
        print(f"Viewing {args.result} at {viewer.url} (Ctrl-C to stop).", flush=True)
        viewer.serve_forever()
    except KeyboardInterrupt:
        print("Stopped.")
    finally:
        viewer.stop()
    return 0
