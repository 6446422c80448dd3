"""A page embedding the 3D viewer the way the clinician view does (an iframe in ``#viewer-3d``)
loads it in Chromium: the viser page connects to the trial's websocket path, the scene gets the
trial's legs, ghost and landscape, and the legs move with the streamed measurements.

Screenshots for the clinician guide: docs/images/viewer-embedded.png (the page) and
docs/images/viewer-scene.png (the viewer alone).
"""

from __future__ import annotations

import http.server
import threading
import time
from collections.abc import Iterator

import pytest

from gaitloop.runtime import events
from gaitloop.viz.demo import DemoFeed, Walker
from gaitloop.viz.viewer import TrialViewer, viewer_url
from tests.browser.conftest import images_dir
from tests.conftest import free_port

pytestmark = pytest.mark.browser

PAGE = """<!doctype html><html><head><meta charset="utf-8"><title>clinician view</title>
<style>body{{font-family:sans-serif;margin:0;background:#f4f5f7}}
header{{padding:10px 16px;background:#1f2933;color:#fff}}
.viewer-3d{{margin:12px;background:#fff;border-radius:6px;padding:8px}}
.viewer-3d iframe{{border:0;width:100%;height:470px}}</style></head>
<body><header>gaitloop · Trial {tid} · 3D VIEW (viser)</header>
<section class="viewer-3d" id="viewer-3d"><iframe title="3D view" src="{src}"></iframe></section>
</body></html>"""


@pytest.fixture
def demo_viewer() -> Iterator[tuple[TrialViewer, int]]:
    bus = events.InProcessBus()
    previous = events.configure_bus(bus)  # the walker publishes on the process-wide bus
    feed = DemoFeed(trial_id=14, device="virtual")
    # 10 frames/s: enough to see motion, and light on a shared CPU's software renderer
    viewer = TrialViewer(feed, host="127.0.0.1", port=free_port(), bus=bus, frame_hz=10)
    assert viewer.start()
    walker = Walker(feed, trial_id=14).start()
    try:
        yield viewer, 14
    finally:
        walker.stop()
        viewer.close()
        events.configure_bus(previous)


@pytest.fixture
def embedding_page(demo_viewer: tuple[TrialViewer, int]) -> Iterator[str]:
    viewer, tid = demo_viewer
    html = PAGE.format(tid=tid, src=viewer_url("127.0.0.1", viewer.port, tid)).encode()

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(html)))
            self.end_headers()
            self.wfile.write(html)

        def log_message(self, *args: object) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", free_port()), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


def _wait(cond, timeout_s: float) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.1)
    return False


# viser's "software WebGL" notice (headless Chromium renders with SwiftShader) would cover the
# scene in the screenshots; hide it in every frame.
HIDE_NOTICES = """document.addEventListener('DOMContentLoaded', () => {
  const s = document.createElement('style');
  s.textContent = '.mantine-Notifications-root { display: none !important; }';
  document.head.appendChild(s);
});"""


def test_the_clinician_page_shows_the_embedded_viewer(browser, embedding_page, demo_viewer) -> None:  # type: ignore[no-untyped-def]
    from PIL import Image

    viewer, tid = demo_viewer
    context = browser.new_context(viewport={"width": 1100, "height": 560})
    context.add_init_script(HIDE_NOTICES)
    page = context.new_page()
    try:
        page.goto(embedding_page)
        frame = page.locator("#viewer-3d iframe").element_handle().content_frame()
        assert frame is not None
        frame.wait_for_selector("canvas", timeout=30_000)
        # the page's websocket path chose the trial; its scene is built and animated
        assert _wait(lambda: list(viewer.client_trials().values()) == [tid], 20)
        cv = viewer._clients[next(iter(viewer.client_trials()))]
        assert _wait(lambda: "landscape/surface" in cv.handles and cv.ghost_key is True, 20)
        first = cv.sample
        assert _wait(lambda: cv.sample != first, 10), "the legs do not move"
        # the GUI panel in the iframe shows the trial, the recommendation and the ghost's source
        # (which change the demo model recommends follows the recommender, so only its form is
        # checked: "Recommendation: Knee ROM 50° → 53°" or the stop)
        frame.wait_for_function(
            "() => ['Trial 14 · S-DEMO · virtual device', 'Ghost: the virtual Lokomat']"
            ".every(t => document.body.innerText.includes(t))"
            " && /Recommendation: (\\S.* → \\S|stop)/.test(document.body.innerText)",
            timeout=30_000, polling=500)
        time.sleep(1.0)  # let the software renderer draw a few frames
        path = images_dir() / "viewer-embedded.png"
        page.screenshot(path=str(path))
        box = page.locator("#viewer-3d iframe").bounding_box()
        assert box is not None
        with Image.open(path) as im:  # the viewer alone, cut from the same capture
            im.crop((int(box["x"]), int(box["y"]), int(box["x"] + box["width"]),
                     int(box["y"] + box["height"]))).save(images_dir() / "viewer-scene.png")
    finally:
        context.close()
