"""The viewer in a real browser: headless Chromium loads the page served for the shipped WAM desk
result, the screenshot must show the arm where the camera sees it, and scrubbing the time slider in
the page (keyboard on the slider, as a user does) must move it. Skipped when no Chromium is installed
(Debian: apt-get install chromium; .ci/run installs it when it can)."""
import io
import socket
from pathlib import Path

import numpy as np
import pytest
import torch

from torch_gvimp.io import load_result
from torch_gvimp.viewer import geometry as geo
from torch_gvimp.viewer.browser import find_chromium

DATA = Path(__file__).parent / "data" / "wam_desk.npz"
W, H = 1000, 700


def _image(png: bytes) -> np.ndarray:
    from PIL import Image
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _robot_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the mean arm's orange (ROBOT_RGB, shaded): red high, green mid, blue low."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > 120) & (r - g > 50) & (g - b > 25) & (r - b > 110)


def _project(points: np.ndarray, camera) -> np.ndarray:
    """World points (P, 3) → pixel (u, v) with viser's camera (OpenCV frame: +z forward, +y down,
    vertical field of view ``fov``)."""
    import viser.transforms as vtf
    R = vtf.SO3(np.asarray(camera.wxyz)).as_matrix()
    pc = (points - np.asarray(camera.position)) @ R
    f = (H / 2) / np.tan(camera.fov / 2)
    return np.stack([W / 2 + f * pc[:, 0] / pc[:, 2], H / 2 + f * pc[:, 1] / pc[:, 2]], 1)


def _expected_box(viewer, t, camera, pad=12):
    k = viewer._index(t)
    pts = viewer.centres[k]
    uv = _project(pts, camera)
    r = float(viewer.model.radii.max()) * (H / 2) / np.tan(camera.fov / 2) / np.linalg.norm(
        pts.mean(0) - np.asarray(camera.position))
    lo, hi = uv.min(0) - r - pad, uv.max(0) + r + pad
    return lo, hi


def _debug(path, img, mask, lo, hi):
    """The screenshot with the arm mask in black and the expected box in green, for a reader."""
    from PIL import Image
    out = img.copy()
    out[mask] = 0
    u0, v0 = np.clip(lo, 0, [W - 1, H - 1]).astype(int)
    u1, v1 = np.clip(hi, 0, [W - 1, H - 1]).astype(int)
    out[v0:v1, [u0, u1]] = out[[v0, v1], u0:u1] = (0, 200, 0)
    Image.fromarray(out.astype(np.uint8)).save(path)


def _inside(mask, lo, hi):
    v, u = np.nonzero(mask)
    return ((u >= lo[0]) & (u <= hi[0]) & (v >= lo[1]) & (v <= hi[1])).sum(), len(u)


def test_geometry_of_the_wam_plan():
    result = load_result(DATA)
    robot = result.problem.robot
    assert geo.end_effector_link(robot) == "wam_dh_7"
    vis = geo.robot_visuals(robot)
    assert {link for link, _, _ in vis} == {"wam_dh_1", "wam_dh_2", "wam_dh_3", "wam_dh_4", "wam_dh_6", "wam_dh_7"}
    # the desk's 12 boxes, each the box of the scene description
    meshes = geo.obstacle_meshes(result.scene, result.problem.sdf)
    assert len(meshes) == 12
    ob = result.scene.obstacles[0]
    np.testing.assert_allclose(meshes[0].bounds, [ob["center"] - ob["size"] / 2, ob["center"] + ob["size"] / 2])
    # Σ_ee = J Σ_qq Jᵀ against central differences of the end-effector position
    b, i, n = 2, 12, 7
    q = result.mean[b, i, :n].double()
    cov = result.marginal_covariances[b, i, :n, :n].double()
    J = torch.stack([(geo.end_effector_positions(robot, q + 1e-6 * e) - geo.end_effector_positions(robot, q - 1e-6 * e))
                     / 2e-6 for e in torch.eye(n, dtype=torch.float64)], -1)
    got = geo.end_effector_covariances(robot, result.mean[b, :, :n].double(), result.marginal_covariances[b, :, :n, :n])
    torch.testing.assert_close(got[i], J @ cov @ J.T, rtol=1e-6, atol=1e-9)
    # the drawn ellipsoid is the 0.997 level set: each vertex at Mahalanobis distance² χ²₃(0.997)
    from scipy.stats import chi2
    c = geo.end_effector_positions(robot, q).numpy()
    v, _ = geo.ellipsoid(c, got[i].numpy(), 3, subdivisions=1)
    d2 = np.einsum("pi,ij,pj->p", v - c, np.linalg.inv(got[i].numpy()), v - c)
    np.testing.assert_allclose(d2, chi2.ppf(0.997, 3), rtol=1e-6)


def test_sdf_only_scene_is_drawn_by_its_zero_level_set():
    from torch_gvimp.sdf import SDFGrid
    sdf = SDFGrid.from_boxes([[0.0, 0.0, 0.0]], [[0.4, 0.6, 0.8]], origin=(-1, -1, -1), shape=(41, 41, 41), cell_size=0.05)
    m = geo.sdf_zero_level_set(sdf)
    np.testing.assert_allclose(m.bounds, [[-0.2, -0.3, -0.4], [0.2, 0.3, 0.4]], atol=0.03)
    sdf2 = SDFGrid.from_boxes([[0.0, 0.0]], [[1.0, 2.0]], origin=(-2, -2), shape=(81, 81), cell_size=0.05)
    (c,) = geo.sdf_contours(sdf2)
    np.testing.assert_allclose([c.min(0), c.max(0)], [[-0.5, -1.0], [0.5, 1.0]], atol=0.03)


def test_port_in_use_is_an_error(capsys):
    from torch_gvimp.cli import main
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["view", str(DATA), "--port", str(port)]) == 2
    err = capsys.readouterr().err.strip()
    assert "in use" in err and len(err.splitlines()) == 1
    assert main(["view", str(DATA.with_name("missing.npz"))]) == 2
    assert main(["view", str(DATA), "--snapshot", "out.jpg"]) == 2


@pytest.mark.slow
def test_browser_shows_the_arm_and_the_scrubber_moves_it(tmp_path):
    exe = find_chromium()
    if exe is None:
        print("SKIP reason: no Chromium (apt-get install chromium) for the headless browser test")
        pytest.skip("no Chromium installed (Debian: apt-get install chromium); the headless browser test needs one")
    from torch_gvimp.viewer import PlanViewer
    from torch_gvimp.viewer.browser import Chromium
    result = load_result(DATA)
    viewer = PlanViewer(result, port=0, samples=0, time=0.0)
    try:
        viewer.gui_ellipsoids.value = False           # their tint would blend into the arm's colour
        with Chromium(W, H, executable=exe) as browser:
            first = _image(viewer.screenshot_with(browser, str(tmp_path / "time0.png")))
            print(f"screenshots in {tmp_path}")
            (client,) = viewer.server.get_clients().values()
            camera = client.camera
            mask0 = _robot_mask(first)
            lo0, hi0 = _expected_box(viewer, 0.0, camera)
            inside, total = _inside(mask0, lo0, hi0)
            assert inside > 400, f"only {inside} arm-coloured pixels where the arm should be ({lo0}, {hi0})"
            _debug(tmp_path / "time0_mask.png", first, mask0, lo0, hi0)
            assert inside > 0.8 * total, f"{total - inside} arm-coloured pixels outside the arm's box"
            # scrub in the page: focus the time slider and press End (the keyboard way to drag it)
            assert browser.evaluate("(() => { const s = document.querySelectorAll('[role=slider]')[0];"
                                    " s.focus(); return document.activeElement === s; })()")
            for kind in ("keyDown", "keyUp"):
                browser.call("Input.dispatchKeyEvent", type=kind, key="End", code="End", windowsVirtualKeyCode=35)
            for _ in range(100):
                if viewer.time > 0:
                    break
                import time
                time.sleep(0.1)
            T = result.problem.total_time
            assert viewer.time == pytest.approx(T), "the page's slider did not reach the server"
            last = _image(browser.screenshot(str(tmp_path / "timeT.png")))
            mask1 = _robot_mask(last)
            lo1, hi1 = _expected_box(viewer, T, camera)
            inside1, total1 = _inside(mask1, lo1, hi1)
            assert inside1 > 400 and inside1 > 0.8 * total1
            # the arm moved: its pixels changed place, the way the projection of its spheres did
            moved = (mask0 ^ mask1).sum()
            assert moved > 0.5 * min(mask0.sum(), mask1.sum())
            c0, c1 = np.argwhere(mask0).mean(0)[::-1], np.argwhere(mask1).mean(0)[::-1]
            e0, e1 = (lo0 + hi0) / 2, (lo1 + hi1) / 2
            assert np.linalg.norm(c1 - c0) > 20
            assert np.dot(c1 - c0, e1 - e0) > 0.5 * np.linalg.norm(c1 - c0) * np.linalg.norm(e1 - e0)
    finally:
        viewer.stop()


def test_tg_view_serves_the_page_on_localhost(capsys):
    import urllib.request
    import torch_gvimp as tg
    result = load_result(DATA)
    viewer = tg.view(result, port=0, samples=2, block=False)
    try:
        assert viewer.url.startswith("http://127.0.0.1:") and viewer.server.get_host() == "127.0.0.1"
        assert viewer.url in capsys.readouterr().out
        page = urllib.request.urlopen(viewer.url, timeout=30).read().decode()
        assert "<html" in page.lower()
        # every plan of the 4-seed result is selectable, the plan handed out first
        assert len(viewer.gui_plan.options) == 4 and viewer.gui_plan.options[0].startswith("#1: plan 2 ")
        viewer.set_plan(3)
        assert viewer.plan == 3 and viewer.traj.seed == 3
        # K from the page: K ghost arms and K end-effector traces
        viewer.set_samples(3)
        assert len(viewer._ghosts) == 3 and len(viewer._traces) == 3
        # the scrubber poses the mean arm at the interpolated plan
        viewer.set_time(1.0)
        k = viewer._index(1.0)
        np.testing.assert_allclose(viewer.arm.spheres[0].position, viewer.centres[k][0], atol=1e-6)
        tr = result.trajectory(rate=50, seed=3)
        np.testing.assert_allclose(viewer.traj.positions[k], tr.positions[k], atol=0)
        # play advances the time (and poses the arm there); pause holds it
        import time
        viewer.gui_play.value = True
        time.sleep(0.6)
        viewer.gui_play.value = False
        t = viewer.time
        assert 1.1 < t < 3.0
        time.sleep(0.3)
        assert viewer.time == t
        np.testing.assert_allclose(viewer.arm.spheres[0].position, viewer.centres[viewer._index(t)][0], atol=1e-6)
    finally:
        viewer.stop()


def test_a_2d_result_is_seen_from_above(tmp_path):
    import torch_gvimp as tg
    from torch_gvimp.io import save_result
    from torch_gvimp.viewer import PlanViewer
    sdf = tg.SDFGrid.from_boxes([[0.0, 0.5]], [[2.0, 2.0]], origin=(-5, -5), shape=(101, 101), cell_size=0.1)
    p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, start=[-4, 0.2], goal=[4, 0.0], n_states=8)
    save_result(tg.GVIPlanner(iterations=3).solve(p), tmp_path / "p.npz")
    viewer = PlanViewer(load_result(tmp_path / "p.npz"), port=0)
    try:
        cam, at = np.asarray(viewer.server.initial_camera.position), np.asarray(viewer.server.initial_camera.look_at)
        d = (at - cam) / np.linalg.norm(at - cam)
        assert d[2] < -0.999                                        # looking straight down
        assert viewer.arm.spheres[0].visible                         # a point robot is its sphere
        assert len(viewer._ellipsoids) == 8
    finally:
        viewer.stop()
