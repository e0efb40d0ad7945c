"""Headless Chromium driven over the DevTools protocol: load the viewer's page and screenshot it.

Used by ``torch-gvimp view --snapshot`` and by the browser test. WebGL runs on SwiftShader (CPU);
viser then shows a "software rendering" notice, which :meth:`Chromium.screenshot` closes before
it captures, so the picture shows the page as a user with a GPU sees it.
"""
from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
import urllib.request

__all__ = ["find_chromium", "Chromium"]

_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome")


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable ($TORCH_GVIMP_CHROMIUM first), or None."""
    env = os.environ.get("TORCH_GVIMP_CHROMIUM")
    if env:
        return env if os.path.isfile(env) else shutil.which(env)
    for name in _NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


class Chromium:
    """One headless Chromium with one page, closed by :meth:`close` (or ``with``).

    Args:
        width, height: the page's viewport in CSS pixels.
        executable: the browser (default :func:`find_chromium`).
        timeout: seconds to wait for the browser to start.
    """

    def __init__(self, width: int = 1280, height: int = 800, executable: str | None = None, timeout: float = 60.0):
        exe = executable or find_chromium()
        if exe is None:
            raise OSError("no Chromium found for the headless snapshot; install it (Debian: apt-get install chromium) "
                          "or set TORCH_GVIMP_CHROMIUM to its path")
        self.width, self.height = int(width), int(height)
        self._profile = tempfile.mkdtemp(prefix="torch_gvimp_chromium_")
        args = [exe, "--headless=new", "--no-sandbox", "--disable-gpu-sandbox", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--hide-scrollbars", "--mute-audio", "--no-first-run",
                "--disable-extensions", "--remote-debugging-port=0", "--remote-allow-origins=*",
                f"--user-data-dir={self._profile}", f"--window-size={self.width},{self.height}", "about:blank"]
        self._proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self._ws = None
        self._id = 0
        try:
            port = self._devtools_port(timeout)
            pages = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10))
            page = next(p for p in pages if p.get("type") == "page")
            from websockets.sync.client import connect
            self._ws = connect(page["webSocketDebuggerUrl"], max_size=64 * 1024 * 1024, open_timeout=timeout)
            self.call("Page.enable")
            self.call("Emulation.setDeviceMetricsOverride", width=self.width, height=self.height,
                      deviceScaleFactor=1, mobile=False)
        except BaseException:
            self.close()
            raise

    def _devtools_port(self, timeout):
        # Chromium prints "DevTools listening on ws://127.0.0.1:PORT/..." on stderr once it is up
        end = time.monotonic() + timeout
        lines = []
        while time.monotonic() < end:
            line = self._proc.stderr.readline()
            if not line:
                if self._proc.poll() is not None:
                    break
                continue
            lines.append(line)
            m = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
            if m:
                return int(m.group(1))
        tail = " | ".join(x.strip() for x in lines[-3:])
        raise OSError(f"headless Chromium did not start (exit status {self._proc.poll()}): {tail}")

    def call(self, method: str, timeout: float = 60.0, **params) -> dict:
        """Send one DevTools command and return its result (events in between are skipped)."""
        self._id += 1
        me = self._id
        self._ws.send(json.dumps({"id": me, "method": method, "params": params}))
        end = time.monotonic() + timeout
        while True:
            msg = json.loads(self._ws.recv(timeout=max(0.1, end - time.monotonic())))
            if msg.get("id") == me:
                if "error" in msg:
                    raise OSError(f"Chromium {method} failed: {msg['error'].get('message')}")
                return msg.get("result", {})

    def open(self, url: str) -> None:
        """Navigate the page to ``url``."""
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page."""
        out = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return out.get("result", {}).get("value")

    def screenshot(self, path: str | None = None, settle: float = 1.0) -> bytes:
        """PNG bytes of the page (written to ``path`` too when given), after closing notices and
        letting the page draw for ``settle`` seconds."""
        self.evaluate("document.querySelectorAll('.mantine-Notification-closeButton, "
                      "[class*=Notification] button').forEach(b => b.click())")
        time.sleep(settle)
        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            with open(path, "wb") as fh:
                fh.write(data)
        return data

    def close(self) -> None:
        if self._ws is not None:
            try:
                self._ws.close()
            except Exception:
                pass
            self._ws = None
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
