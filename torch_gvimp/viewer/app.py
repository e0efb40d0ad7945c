"""The plan viewer: a viser web page showing a :class:`~torch_gvimp.PlanResult`.

The page holds the scene's obstacles, the robot (URDF visual meshes, or its collision spheres), the
mean plan animated by GP interpolation (play, pause, scrub by time), K trajectories drawn from the
plan's Gaussian (ghost arms and end-effector traces; K set in the page), the end-effector's 0.997
ellipsoid at each support state (see :mod:`torch_gvimp.viewer.geometry`), a selector over every plan
of a multi-seed result (ranked) and the cost parts per iteration of the selected plan. 2-D results
are drawn in the plane z = 0 and seen from above.
"""
from __future__ import annotations

import math
import socket
import threading
import time as _time

import numpy as np
import torch

from ..trajectory import handed_out_index, trajectory
from . import geometry as geo

__all__ = ["PlanViewer", "view", "ROBOT_RGB"]

ROBOT_RGB = (235, 110, 20)          # the mean arm (the browser test looks for this colour)
GHOST_RGB = (40, 110, 230)
SPHERE_RGB = (230, 60, 60)
OBSTACLE_RGB = (150, 150, 160)
OBSTACLE_RGB_2D = (70, 70, 85)      # seen from above the lit top face must still read as an obstacle
ELLIPSOID_RGB = (120, 60, 200)
TRACE_RGB = (40, 110, 230)
MEAN_TRACE_RGB = (150, 30, 120)
ANIMATION_RATE = 50.0               # Hz of the interpolated plan the page steps through
MAX_SAMPLES = 30


def _check_port_free(host: str, port: int) -> None:
    """viser moves on to the next port when one is taken; a user who asked for ``port`` should hear."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as err:
            raise OSError(f"cannot serve on {host}:{port} ({err.strerror or err}); the port is in use or the address "
                          "is not this machine's: pick another with --port (0 picks a free one) or --host") from None


def _wxyz(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation → (..., 4) unit quaternion (w, x, y, z)."""
    import viser.transforms as vtf
    return vtf.SO3.from_matrix(R).wxyz


class _RobotModel:
    """Where the robot's drawable parts are for a batch of configurations."""

    def __init__(self, robot):
        self.robot = robot
        self.visuals = geo.robot_visuals(robot)
        self.links = sorted({link for link, _, _ in self.visuals}, key=robot.link_names.index) if self.visuals else []
        self.radii = robot.sphere_radii(torch.zeros(1, dtype=torch.float64)).detach().cpu().numpy().reshape(-1)
        self.planar = robot.workspace_dim == 2

    def link_poses(self, q: np.ndarray):
        """q: (..., n) → positions (..., L, 3) and wxyz (..., L, 4) of the visual links."""
        T = self.robot.link_transforms(torch.tensor(q, dtype=torch.float64), self.links).numpy()
        return T[..., :3, 3], _wxyz(T[..., :3, :3])

    def spheres(self, q: np.ndarray) -> np.ndarray:
        """q: (..., n) → (..., S, 3) sphere centres (z = 0 in 2-D)."""
        c = self.robot.sphere_centers(torch.tensor(q, dtype=torch.float64)).detach().numpy()
        if c.shape[-1] == 2:
            c = np.concatenate([c, np.zeros_like(c[..., :1])], -1)
        return c

    def ee(self, q: np.ndarray) -> np.ndarray:
        return geo.end_effector_positions(self.robot, torch.tensor(q, dtype=torch.float64)).detach().numpy()


class _ArmDrawing:
    """One drawn copy of the robot: visual meshes under per-link frames, and/or collision spheres."""

    def __init__(self, server, model: _RobotModel, name: str, rgb, opacity=None, spheres_visible=False):
        self.model, self.frames, self.spheres = model, [], []
        self.has_visuals = bool(model.visuals)
        for k, link in enumerate(model.links):
            frame = server.scene.add_frame(f"{name}/link{k}", show_axes=False)
            self.frames.append(frame)
            for j, (vl, mesh, _) in enumerate(model.visuals):
                if vl == link:
                    server.scene.add_mesh_simple(f"{name}/link{k}/visual{j}", np.asarray(mesh.vertices, np.float32),
                                                 np.asarray(mesh.faces, np.uint32), color=rgb, opacity=opacity)
        show = spheres_visible or not self.has_visuals
        for j, r in enumerate(model.radii):
            h = server.scene.add_icosphere(f"{name}/sphere{j}", radius=float(r), subdivisions=2,
                                           color=rgb if not self.has_visuals else SPHERE_RGB,
                                           opacity=opacity if not self.has_visuals else 0.45, visible=show)
            self.spheres.append(h)

    def show_spheres(self, visible: bool) -> None:
        for h in self.spheres:
            h.visible = visible or not self.has_visuals

    def pose(self, link_pos, link_wxyz, centres) -> None:
        for k, f in enumerate(self.frames):
            f.position, f.wxyz = link_pos[k], link_wxyz[k]
        for j, h in enumerate(self.spheres):
            if h.visible:                 # hidden spheres follow when shown (see show_spheres' caller)
                h.position = centres[j]

    def remove(self) -> None:
        for h in self.frames + self.spheres:
            h.remove()


class PlanViewer:
    """Serve a result in the browser.

    Args:
        result: a :class:`~torch_gvimp.PlanResult` whose ``problem`` is set (e.g. from
            :func:`torch_gvimp.load_result`); ``scene`` (set by load_result) gives the obstacles'
            shapes, else the SDF's zero level set is drawn.
        host, port: where to serve (port 0: a free one). The default host 127.0.0.1 keeps the
            page on this machine.
        samples: K trajectories drawn at first (changed in the page).
        time: plan time shown at first (default: half way).
        seed: plan shown first (default: the one handed out).
    """

    def __init__(self, result, host: str = "127.0.0.1", port: int = 8080, samples: int = 5, time: float | None = None,
                 seed: int | None = None):
        import viser
        if result.problem is None:
            raise ValueError("the result has no problem (robot, scene), so there is nothing to draw; load it with "
                             "torch_gvimp.load_result from a file whose robot/scene files are in place")
        self.result = result
        self.problem = result.problem
        self.model = _RobotModel(self.problem.robot)
        self.dim = self.problem.robot.workspace_dim
        self.B = result.mean.shape[0]
        self.best = handed_out_index(result)
        self.plan = self.best if seed is None else int(seed)
        self.k = int(min(max(samples, 0), MAX_SAMPLES))
        if port:
            _check_port_free(host, port)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        if port and self.server.get_port() != port:
            bound = self.server.get_port()
            self.server.stop()
            raise OSError(f"cannot serve on {host}:{port}: it is in use (viser moved to {bound}); pick another "
                          "with --port (0 picks a free one)")
        self.host, self.port = host, self.server.get_port()
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._ghosts, self._traces, self._ellipsoids = [], [], []
        self._draw_scene()
        self.arm = _ArmDrawing(self.server, self.model, "/robot/mean", ROBOT_RGB)
        self._build_gui()
        self._select_plan(self.plan, keep_time=False)
        self.set_time(self.problem.total_time / 2 if time is None else float(time))
        self._player = threading.Thread(target=self._play_loop, daemon=True)
        self._player.start()

    # ------------------------------------------------------------------ public
    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.port}"

    @property
    def time(self) -> float:
        return float(self.gui_time.value)

    def set_time(self, t: float) -> None:
        """Show the plan at time t (s): moves the scrubber, which poses the arms."""
        t = min(max(float(t), 0.0), float(self.problem.total_time))
        self.gui_time.value = t
        self._show_time(t)

    def set_plan(self, b: int) -> None:
        """Show plan (batch element) b."""
        self.gui_plan.value = self._plan_labels[int(b)]

    def set_samples(self, k: int) -> None:
        """Draw k sampled trajectories."""
        self.gui_samples.value = int(k)

    def snapshot(self, path: str, width: int = 1280, height: int = 800, timeout: float = 120.0) -> bytes:
        """Load this page in headless Chromium and write a PNG screenshot of it to ``path``."""
        from .browser import Chromium
        with Chromium(width, height) as browser:
            return self.screenshot_with(browser, path, timeout=timeout)

    def screenshot_with(self, browser, path: str | None = None, timeout: float = 120.0, settle: float = 6.0) -> bytes:
        """Screenshot this page in an open :class:`~torch_gvimp.viewer.browser.Chromium` (the page is
        loaded afresh, so it shows the viewer's current state)."""
        before = set(self.server.get_clients())
        browser.open(self.url)
        end = _time.monotonic() + timeout
        while not (set(self.server.get_clients()) - before):
            if _time.monotonic() > end:
                raise OSError(f"headless Chromium did not connect to {self.url} within {timeout:.0f} s")
            _time.sleep(0.1)
        _time.sleep(settle)                      # the scene arrives after the connection and fades in
        return browser.screenshot(path)

    def serve_forever(self) -> None:
        while not self._stop.is_set():
            _time.sleep(0.5)

    def stop(self) -> None:
        self._stop.set()
        self.server.stop()

    # ------------------------------------------------------------------ scene
    def _draw_scene(self):
        from ..sdf.scene import drawing_grid
        sc = self.server.scene
        sdf = drawing_grid(self.problem.sdf)      # a grid-free PrimitiveSDF: its values over its padded bounds
        meshes = geo.obstacle_meshes(getattr(self.result, "scene", None), sdf)
        if not meshes and self.dim == 3:
            level = geo.sdf_zero_level_set(sdf)
            meshes = [] if level is None else [level]
        for i, m in enumerate(meshes):
            sc.add_mesh_simple(f"/scene/obstacle{i}", np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32),
                               color=OBSTACLE_RGB if self.dim == 3 else OBSTACLE_RGB_2D,
                               opacity=0.9 if self.dim == 3 else None, flat_shading=True)
        if not meshes and self.dim == 2:
            # an SDF-only 2-D scene: its inside (sdf < 0) filled, under its zero contour
            inside = (sdf.values.detach().cpu().double().numpy() < 0).T[::-1]       # rows: y from the top
            rgba = np.zeros(inside.shape + (4,), np.uint8)
            rgba[inside] = OBSTACLE_RGB_2D + (255,)
            lo2 = sdf.origin.detach().cpu().double().numpy()
            ext = float(sdf.cell_size) * (np.asarray(sdf.values.shape) - 1)
            sc.add_image("/scene/inside", rgba, float(ext[0]), float(ext[1]), format="png",
                         position=(lo2[0] + ext[0] / 2, lo2[1] + ext[1] / 2, -1e-3 * float(ext.max())))
            for i, c in enumerate(geo.sdf_contours(sdf)):
                pts = np.concatenate([c, np.zeros((len(c), 1))], 1)
                seg = np.stack([pts[:-1], pts[1:]], 1)
                sc.add_line_segments(f"/scene/contour{i}", seg.astype(np.float32), OBSTACLE_RGB,
                                     thickness=2.0, thickness_units="screen")
        lo = sdf.origin.detach().cpu().double().numpy()
        hi = lo + float(sdf.cell_size) * (np.asarray(sdf.values.shape) - 1)
        if self.dim == 2:
            lo, hi = np.append(lo, 0.0), np.append(hi, 0.0)
            centre = (lo + hi) / 2
            span = float(np.max(hi - lo))
            # below the obstacle slabs (their top face is z = 0), so the two never fight for a pixel
            below = centre - np.array([0.0, 0.0, 1.05 * geo._flat_height(sdf)])
            sc.add_grid("/scene/grid", width=float(hi[0] - lo[0]), height=float(hi[1] - lo[1]), position=below,
                        cell_size=float(10 ** math.floor(math.log10(span / 10))), plane="xy")
            self.server.scene.set_up_direction("+y")
            self.server.initial_camera.position = (centre[0], centre[1] - 1e-3 * span, 1.3 * span)
            self.server.initial_camera.look_at = tuple(centre)
            self.server.initial_camera.up = (0.0, 1.0, 0.0)
        else:
            self.server.scene.set_up_direction("+z")
            q = self.result.mean[:, :, : self.problem.dof].reshape(-1, self.problem.dof).double().numpy()
            pts = [self.model.spheres(q).reshape(-1, 3)] + [np.asarray(m.vertices) for m in meshes]
            pts = np.concatenate(pts, 0)
            lo3, hi3 = np.maximum(pts.min(0), lo), np.minimum(pts.max(0), hi)
            centre = 0.5 * (lo3 + hi3)
            span = float(np.linalg.norm(hi3 - lo3))
            self.server.initial_camera.position = tuple(centre + span * np.array([-0.55, -0.75, 0.45]))
            self.server.initial_camera.look_at = tuple(centre)
        for name, s, rgb in (("start", self.problem.start_state, (40, 170, 60)), ("goal", self.problem.goal_state, (200, 40, 40))):
            p = self.model.ee(s[0, : self.problem.dof].double().numpy())
            sc.add_icosphere(f"/scene/{name}", radius=0.015 * self._span(), color=rgb, position=p)

    def _span(self) -> float:
        from ..sdf.scene import drawing_grid
        sdf = drawing_grid(self.problem.sdf)
        return float(sdf.cell_size) * (max(sdf.values.shape) - 1)

    # ------------------------------------------------------------------ GUI
    def _plan_order(self):
        """Plans in the order of the stored ranking of distinct solutions (the plan handed out
        first), each group's other members after it; without a ranking, by total objective."""
        total = torch.nan_to_num(self.result.costs["total"].detach().cpu(), nan=math.inf)
        by_cost = [int(b) for b in torch.argsort(total)]
        group = {}
        for sol in (getattr(self.result, "solutions", None) or []):
            s = sol if isinstance(sol, dict) else sol.to_dict()
            for b in [s["index"]] + list(s.get("members", [])):
                group.setdefault(int(b), int(s["rank"]))
        order = [self.best] + [b for b in sorted(by_cost, key=lambda b: (group.get(b, math.inf), by_cost.index(b)))
                               if b != self.best]
        free = self.result.collision_free.detach().cpu().tolist()
        labels = {}
        for rank, b in enumerate(order, 1):
            tag = ", handed out" if b == self.best else ""
            sol = f", solution {group[b]}" if b in group else ""
            labels[b] = (f"#{rank}: plan {b} (total {float(total[b]):.4g}, "
                         f"{'collision free' if free[b] else 'collides'}{sol}{tag})")
        return order, labels

    def _build_gui(self):
        gui = self.server.gui
        r = self.result
        order, self._plan_labels = self._plan_order()
        self._label_to_plan = {v: k for k, v in self._plan_labels.items()}
        gui.add_markdown(f"**torch_gvimp plan**: {self.B} plan(s), {self.problem.n_states} support states over "
                         f"{self.problem.total_time:g} s, {self.problem.dof} dof")
        self.gui_plan = gui.add_dropdown("Plan", tuple(self._plan_labels[b] for b in order),
                                         initial_value=self._plan_labels[self.plan])
        step = 1.0 / ANIMATION_RATE
        self.gui_time = gui.add_slider("Time (s)", 0.0, float(self.problem.total_time), step, 0.0)
        self.gui_play = gui.add_checkbox("Play", False)
        self.gui_speed = gui.add_slider("Speed", 0.1, 2.0, 0.1, 1.0)
        self.gui_samples = gui.add_slider("Samples K", 0, MAX_SAMPLES, 1, self.k)
        self.gui_ghosts = gui.add_checkbox("Ghost arms", True)
        self.gui_traces = gui.add_checkbox("End-effector traces", True)
        self.gui_spheres = gui.add_checkbox("Collision spheres", not self.model.visuals)
        self.gui_ellipsoids = gui.add_checkbox("0.997 end-effector ellipsoids", True)
        self._plot = None
        self._plot_folder = gui.add_folder("Cost per iteration")

        @self.gui_time.on_update
        def _(_):
            self._show_time(self.gui_time.value)

        @self.gui_plan.on_update
        def _(_):
            self._select_plan(self._label_to_plan[self.gui_plan.value], keep_time=True)

        @self.gui_samples.on_update
        def _(_):
            with self._lock:
                self.k = int(self.gui_samples.value)
                self._draw_samples()
                self._show_time(self.gui_time.value)

        @self.gui_spheres.on_update
        def _(_):
            for arm in [self.arm] + self._ghosts:
                arm.show_spheres(self.gui_spheres.value)
            self._show_time(self.gui_time.value)

        @self.gui_ghosts.on_update
        def _(_):
            self._draw_samples()
            self._show_time(self.gui_time.value)

        @self.gui_traces.on_update
        def _(_):
            for h in self._traces:
                h.visible = self.gui_traces.value

        @self.gui_ellipsoids.on_update
        def _(_):
            for h in self._ellipsoids:
                h.visible = self.gui_ellipsoids.value

    def _draw_costs(self):
        import viser.uplot as up
        hist = self.result.history
        keys = [k for k in hist if k not in ("temperature", "step")]
        b = self.plan
        x = np.arange(hist[keys[0]].shape[0], dtype=np.float64)
        data = (x,) + tuple(np.asarray(hist[k][:, b].detach().cpu(), dtype=np.float64) for k in keys)
        # the first iterations fall by orders of magnitude: a log axis when every part is positive
        positive = all(np.all(np.isfinite(d) & (d > 0)) for d in data[1:])
        y_scale = up.Scale(distr=3, log=10) if positive else up.Scale(distr=4)
        palette = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#222222", "#8c564b", "#e377c2"]
        series = (up.Series(label="iteration"),) + tuple(
            up.Series(label=k, stroke=palette[i % len(palette)], width=2) for i, k in enumerate(keys))
        if self._plot is not None:
            self._plot.remove()
        with self._plot_folder:
            self._plot = self.server.gui.add_uplot(data, series, title=f"plan {b}: cost parts",
                                                   scales={"x": up.Scale(time=False), "y": y_scale}, aspect=1.4)

    # ------------------------------------------------------------------ plan drawing
    def _select_plan(self, b: int, keep_time: bool):
        with self._lock:
            self.plan = int(b)
            n = self.problem.dof
            self.traj = trajectory(self.result, rate=ANIMATION_RATE, seed=self.plan)
            self.pos, self.wxyz = self.model.link_poses(self.traj.positions) if self.model.links else (None, None)
            self.centres = self.model.spheres(self.traj.positions)
            sc = self.server.scene
            for h in self._ellipsoids:
                h.remove()
            self._ellipsoids = []
            mean_q = self.result.mean[self.plan, :, :n].double()
            cov = self.result.marginal_covariances[self.plan, :, :n, :n].double()
            ee = self.model.ee(mean_q.numpy())
            covs = geo.end_effector_covariances(self.problem.robot, mean_q, cov).numpy()
            for i in range(self.problem.n_states):
                if self.dim == 2:              # seen from above an outline reads better than a filled disc
                    ring = geo.ellipse(ee[i], covs[i])
                    self._ellipsoids.append(sc.add_line_segments(
                        f"/plan/ellipsoid{i}", np.stack([ring[:-1], ring[1:]], 1).astype(np.float32), ELLIPSOID_RGB,
                        thickness=1.5, thickness_units="screen", visible=self.gui_ellipsoids.value))
                    continue
                v, f = geo.ellipsoid(ee[i], covs[i], self.dim)
                self._ellipsoids.append(sc.add_mesh_simple(
                    f"/plan/ellipsoid{i}", v.astype(np.float32), f.astype(np.uint32), color=ELLIPSOID_RGB,
                    opacity=0.12, visible=self.gui_ellipsoids.value))
            path = self.model.ee(self.traj.positions)
            sc.add_line_segments("/plan/mean_trace", np.stack([path[:-1], path[1:]], 1).astype(np.float32),
                                 MEAN_TRACE_RGB, thickness=3.0, thickness_units="screen")
            self._draw_samples()
            self._draw_costs()
            if keep_time:
                self._show_time(self.gui_time.value)

    def _draw_samples(self):
        with self._lock:
            for g in self._ghosts:
                g.remove()
            for h in self._traces:
                h.remove()
            self._ghosts, self._traces = [], []
            self.sample_pos = self.sample_wxyz = self.sample_centres = None
            if self.k == 0:
                return
            gen = torch.Generator().manual_seed(0)
            tr = trajectory(self.result, rate=ANIMATION_RATE, seed=self.plan, samples=self.k, generator=gen)
            qs = np.stack([s.positions for s in tr.samples])                         # (K, T, n)
            if self.model.links:
                self.sample_pos, self.sample_wxyz = self.model.link_poses(qs)
            self.sample_centres = self.model.spheres(qs)
            ee = self.model.ee(qs)                                                   # (K, T, 3)
            for j in range(self.k):
                self._traces.append(self.server.scene.add_line_segments(
                    f"/plan/sample_trace{j}", np.stack([ee[j, :-1], ee[j, 1:]], 1).astype(np.float32), TRACE_RGB,
                    thickness=1.5, thickness_units="screen", visible=self.gui_traces.value))
                if self.gui_ghosts.value:
                    g = _ArmDrawing(self.server, self.model, f"/plan/ghost{j}", GHOST_RGB, opacity=0.2,
                                    spheres_visible=self.gui_spheres.value)
                    self._ghosts.append(g)

    def _index(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.traj.times, t + 1e-9, side="right") - 1, 0, len(self.traj.times) - 1))

    def _show_time(self, t: float):
        with self._lock, self.server.atomic():
            k = self._index(float(t))
            self.arm.pose(None if self.pos is None else self.pos[k], None if self.wxyz is None else self.wxyz[k],
                          self.centres[k])
            for j, g in enumerate(self._ghosts):
                g.pose(None if self.sample_pos is None else self.sample_pos[j, k],
                       None if self.sample_wxyz is None else self.sample_wxyz[j, k], self.sample_centres[j, k])

    def _play_loop(self):
        last = _time.monotonic()
        while not self._stop.is_set():
            _time.sleep(1 / 30)
            now = _time.monotonic()
            if self.gui_play.value:
                t = self.gui_time.value + (now - last) * float(self.gui_speed.value)
                if t > self.problem.total_time:
                    t = 0.0
                self.gui_time.value = t               # its callback poses the arms
            last = now


def view(result, host: str = "127.0.0.1", port: int = 8080, samples: int = 5, block: bool = True) -> PlanViewer:
    """Serve ``result`` in the browser (see :class:`PlanViewer`) and print the URL; with ``block``
    (default) serve until Ctrl-C, else return the running viewer (stop it with ``.stop()``)."""
    viewer = PlanViewer(result, host=host, port=port, samples=samples)
    print(f"torch_gvimp viewer at {viewer.url}", flush=True)
    if block:
        try:
            viewer.serve_forever()
        except KeyboardInterrupt:
            pass
        finally:
            viewer.stop()
    return viewer
