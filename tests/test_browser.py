"""The report and the 3D viewer in a real browser: headless Chromium (Debian's, installed by the
Makefile) opens each page offline; its scripts must run without a console error, the 3D scene
must be in the DOM, and a screenshot is kept in the test's tmp dir."""

import base64
import json
import re
import shutil
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest
import trimesh
import websocket

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


class Browser:
    """Headless Chromium driven over the DevTools protocol (websocket-client): every console message
    with its level, uncaught exceptions and the browser's own error log entries are collected."""

    def __init__(self, profile: Path):
        assert CHROMIUM, (
            "the browser test needs Debian's chromium: run `make test` as root, or apt-get install chromium"
        )
        self.proc = subprocess.Popen(
            [
                CHROMIUM,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--hide-scrollbars",
                "--window-size=1200,900",
                "--remote-debugging-port=0",
                f"--user-data-dir={profile}",
                "--proxy-server=127.0.0.1:9",  # nothing from the network: the pages must be self-contained
                "--proxy-bypass-list=<-loopback>",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 60
        while not (port_file.is_file() and port_file.read_text().strip()):
            assert time.monotonic() < deadline and self.proc.poll() is None, "chromium did not start"
            time.sleep(0.1)
        port = port_file.read_text().split()[0]
        pages = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=10).read())
        target = next(p for p in pages if p["type"] == "page")
        self.ws = websocket.create_connection(target["webSocketDebuggerUrl"], timeout=120, suppress_origin=True)
        self.next_id, self.events = 0, []
        for method in ("Runtime.enable", "Log.enable", "Page.enable"):
            self.call(method)

    def call(self, method: str, **params) -> dict:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.next_id:
                assert "error" not in msg, msg["error"]
                return msg.get("result", {})
            self.events.append(msg)

    def open(self, page: Path, ready: str, timeout_s: float = 90.0) -> None:
        """Load the page and wait until the JavaScript expression `ready` is true."""
        self.events.clear()
        self.call("Page.navigate", url=page.resolve().as_uri())
        deadline = time.monotonic() + timeout_s
        while not self.evaluate(ready):
            assert time.monotonic() < deadline, f"{page.name}: {ready} never became true"
            time.sleep(0.2)

    def evaluate(self, expression: str):
        """The value of a JavaScript expression (a promise is awaited)."""
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        return result["result"].get("value")

    def problems(self) -> list[str]:
        """Console errors, uncaught exceptions and the browser's error entries since the page was opened."""
        out = []
        for e in self.events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.consoleAPICalled" and p["type"] in ("error", "assert"):
                out.append("console.error: " + " ".join(str(a.get("value", a.get("description"))) for a in p["args"]))
            elif m == "Runtime.exceptionThrown":
                out.append("exception: " + p["exceptionDetails"].get("exception", {}).get("description", str(p)))
            elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
                out.append(f"browser: {p['entry']['text']} ({p['entry'].get('url', '')})")
        return out

    def screenshot(self, out: Path) -> None:
        out.write_bytes(base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"]))

    def close(self) -> None:
        self.ws.close()
        self.proc.terminate()
        self.proc.wait(timeout=30)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    b = Browser(tmp_path_factory.mktemp("chromium-profile"))
    yield b
    b.close()


@pytest.fixture(scope="module")
def boeing(sample_run):
    """The BOEING board job (a probed surface, the compensated ink path on it), run once."""
    return sample_run("boeing-board") / "out"


def test_viewer_draws_the_cell_offline(boeing, browser, tmp_path):
    browser.open(boeing / "viewer.html", "document.querySelector('[data-robohm-scene=ready]') !== null")
    assert browser.problems() == []
    # the 3D scene is in the DOM: plotly's WebGL container with its canvas
    assert browser.evaluate("document.querySelectorAll('.gl-container canvas').length") >= 1
    legend = browser.evaluate("Array.from(document.querySelectorAll('.legendtext')).map(e => e.textContent)")
    for name in ("table", "robot and tool", "measured surface", "ink", "TCP"):
        assert name in legend, (name, legend)
    # the play button moves the robot: the TCP marker leaves the first path point
    before = browser.evaluate("JSON.stringify(document.getElementById('robohm-cell').data.at(-1).x)")
    browser.evaluate(
        "Plotly.animate('robohm-cell', [document.getElementById('robohm-cell')._transitionData"
        "._frames.at(-1).name], {frame: {duration: 0}, transition: {duration: 0}})"
    )
    time.sleep(1.0)
    after = browser.evaluate("JSON.stringify(document.getElementById('robohm-cell').data.at(-1).x)")
    assert before != after
    # the "work zone" button zooms onto the path: a cube around it, a few hundred mm wide
    browser.evaluate(
        "Array.from(document.querySelectorAll('.updatemenu-button')).find(b => b.textContent === 'work zone')"
        ".dispatchEvent(new MouseEvent('click', {bubbles: true}))"
    )
    time.sleep(1.0)
    zone = browser.evaluate("document.getElementById('robohm-cell').layout.scene.xaxis.range")
    assert zone is not None and 100 < zone[1] - zone[0] < 3000
    assert browser.problems() == []
    browser.screenshot(tmp_path / "viewer.png")
    assert (tmp_path / "viewer.png").stat().st_size > 20_000  # a picture, not a blank page


def test_report_renders_with_its_own_fonts(boeing, browser, tmp_path):
    browser.open(boeing / "report.html", "document.readyState === 'complete'")
    assert browser.problems() == []
    text = browser.evaluate("document.body.innerText")
    assert "PASSED" in text and "np.float64" not in text
    assert re.search(r"cycle time\s+\d+ (h \d\d min|min \d\d s)", text), text[:800]
    # the embedded font subsets load and cover the job's text, its CJK glyphs included
    assert browser.evaluate("document.fonts.load('16px robohm-1', '激光').then(f => f.length)") == 1
    assert browser.evaluate("document.fonts.load('16px robohm-0', 'PASSED').then(f => f.length)") == 1
    assert browser.evaluate("document.fonts.check('16px robohm-1', '激光')")
    assert browser.evaluate("document.querySelector('a[href=\"viewer.html\"]') !== null")
    browser.screenshot(tmp_path / "report.png")
    assert (tmp_path / "report.png").stat().st_size > 20_000


def test_cell_glb_holds_the_scene(boeing):
    """cell.glb loads back (trimesh) with the table, the robot and the path's lines."""
    scene = trimesh.load(boeing / "cell.glb", force="scene")
    names = set(scene.geometry)
    assert {"table", "robot"} <= names and any(n.startswith("path ink") for n in names), names
    table = scene.geometry["table"]
    assert abs(table.bounds[1][2] - 735.0) < 1e-6  # the build plate's height, mm, as the cell gives it
