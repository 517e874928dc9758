"""The page the dashboard serves: viser's own client with one small script added.

viser 1.1.1 has no option for three things the dashboard needs in the browser, so the
server hands out a copy of viser's ``index.html`` with :data:`PAGE_SCRIPT` in its head:

* **Keys meant for a widget stay with it.** viser's camera listens to ``keydown`` on the
  ``document`` (``client/src/CameraControls.tsx``: WASD/QE and the arrow keys move the camera)
  and skips only ``input``/``textarea``/``select`` targets (``utils/isFormElement.ts``). A
  Mantine slider thumb is a ``div role="slider"``, so five ArrowRight on a focused slider also
  swung the camera. The script stops a camera key's ``keydown`` on ``<body>`` when its target
  is a page element other than the body or the 3D canvas: React has already handled it at its
  root (inside ``<body>``), so the widget works, and the camera's document listener never sees it.
* **Follow robot.** While the panel's *follow robot* box is ticked, every animation frame
  moves the camera's orbit target (and with it the camera) by the robot's displacement on the
  ground (``cameraControl.moveTo``): the user's own orbiting and zooming still work, around
  the robot. Jumps over 0.5 m in the first 5 s after the page opens are the robot being
  placed (the first camera is already set relative to it), not followed.
* **No upload toast.** viser shows "File uploaded successfully." once the bytes have arrived,
  before the dashboard has read the file; the dashboard says itself whether the preset was
  loaded or refused (one place for messages), so that toast is hidden.

The page is held in memory (the dashboard writes nowhere but its presets folder) and served
by viser's own HTTP handler: :func:`serving_page` gives viser a root whose ``index.html`` is
that page while the server is built.
"""

from __future__ import annotations

import contextlib
import json
import threading
from collections.abc import Iterator
from pathlib import Path

#: Label of the panel's checkbox that the script reads (the panel makes it).
FOLLOW_LABEL = "follow robot"
#: Scene node the camera follows (``app/scene.py``).
FOLLOW_NODE = "/robot"

PAGE_SCRIPT = """
(() => {
  "use strict";
  const CAMERA_KEYS = new Set(["KeyW", "KeyA", "KeyS", "KeyD", "KeyQ", "KeyE",
    "ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight"]);
  const FOLLOW_LABEL = @FOLLOW_LABEL@, FOLLOW_NODE = @FOLLOW_NODE@;
  const onPage = (t) => t instanceof Element && t !== document.body &&
    t !== document.documentElement && !(t instanceof HTMLCanvasElement);
  const keepKeys = (e) => {
    if (CAMERA_KEYS.has(e.code) && onPage(e.target)) e.stopPropagation();
  };
  let followBox = null;
  const following = () => {
    if (followBox === null || !followBox.isConnected) {
      followBox = null;
      for (const label of document.querySelectorAll("label")) {
        if (label.textContent.trim() === FOLLOW_LABEL && label.htmlFor) {
          followBox = document.getElementById(label.htmlFor);
          break;
        }
      }
    }
    return followBox !== null && followBox.checked === true;
  };
  let last = null;
  const opened = performance.now();
  const follow = () => {
    requestAnimationFrame(follow);
    const m = window.__viserMutable;
    const node = m && m.nodeRefFromName ? m.nodeRefFromName[FOLLOW_NODE] : undefined;
    if (!m || !m.cameraControl || !m.camera || !node || !following()) { last = null; return; }
    // The pose viser last received (the drawn matrices may lag it by a render).
    const p = node.parent ? node.parent.localToWorld(node.position.clone()) : node.position.clone();
    if (last !== null) {
      const d = p.clone().sub(last);
      const up = m.camera.up.clone().normalize();
      d.addScaledVector(up, -d.dot(up));  // along the ground only
      // The first placements after the page opens (the robot frame is created at the
      // origin, then put where the robot is) are not motion: the first camera is already
      // set relative to the robot.
      const settling = performance.now() - opened < 5000 && d.lengthSq() > 0.25;
      if (d.lengthSq() > 1e-12 && !settling) {
        const target = m.cameraControl.getTarget(p.clone());
        m.cameraControl.moveTo(target.x + d.x, target.y + d.y, target.z + d.z, false);
        if (m.requestRender) m.requestRender();
      }
    }
    last = p;
  };
  const hideUploadToasts = () => {
    for (const n of document.querySelectorAll(".mantine-Notification-root")) {
      if (n.style.display !== "none" &&
          n.textContent.includes("File uploaded successfully.")) n.style.display = "none";
    }
  };
  const start = () => {
    document.body.addEventListener("keydown", keepKeys);
    new MutationObserver(hideUploadToasts).observe(document.body,
      { childList: true, subtree: true, characterData: true });
    requestAnimationFrame(follow);
  };
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
"""
PAGE_SCRIPT = PAGE_SCRIPT.replace("@FOLLOW_LABEL@", json.dumps(FOLLOW_LABEL))
PAGE_SCRIPT = PAGE_SCRIPT.replace("@FOLLOW_NODE@", json.dumps(FOLLOW_NODE))

_lock = threading.Lock()


class _Page:
    """viser's ``index.html`` with :data:`PAGE_SCRIPT`, held in memory (nothing is written:
    the dashboard writes only in its presets folder)."""

    def __init__(self, html: str) -> None:
        head = html.index("<head>") + len("<head>")
        self._bytes = (html[:head] + f"<script>{PAGE_SCRIPT}</script>" + html[head:]).encode()

    def is_file(self) -> bool:
        return True

    def read_bytes(self) -> bytes:
        return self._bytes


class _ClientRoot:
    """What viser's HTTP handler is given as its root: ``root / "index.html"`` is the page
    above, any other name the file in viser's build folder. The handler only joins a name
    to the root, asks ``is_file()``, reads the bytes and caches them by the joined object."""

    def __init__(self, build: Path) -> None:
        self._build = build
        self._page = _Page((build / "index.html").read_text(encoding="utf-8"))

    def __truediv__(self, relpath: str) -> _Page | Path:
        return self._page if relpath == "index.html" else self._build / relpath


_root: _ClientRoot | None = None


def client_root() -> _ClientRoot:
    """The served root: viser's build folder with the page of :class:`_Page` (made once)."""
    global _root
    with _lock:
        if _root is None:
            import viser

            _root = _ClientRoot(Path(viser.__file__).resolve().parent / "client" / "build")
        return _root


def page_html() -> str:
    """The page the dashboard serves (for tests)."""
    return client_root()._page.read_bytes().decode()


@contextlib.contextmanager
def serving_page() -> Iterator[None]:
    """While active, a ``viser.ViserServer`` being built serves :func:`client_root` instead
    of viser's own folder.

    viser builds its HTTP server with a fixed root (``viser/client/build``); this swaps the
    ``infra.WebsockServer`` it constructs for one given :func:`client_root` (under a lock;
    another server built meanwhile in this process would serve the same page, which is
    harmless). Other wrappers of the server (``app/security.py``) compose with it.
    """
    from viser import infra

    root = client_root()
    original = infra.WebsockServer

    class _Rooted(original):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs) -> None:
            kwargs["http_server_root"] = root
            super().__init__(*args, **kwargs)

    with _lock:
        infra.WebsockServer = _Rooted
        try:
            yield
        finally:
            infra.WebsockServer = original


def viser_server(host: str, port: int):  # -> viser.ViserServer
    """A plain ``viser.ViserServer`` serving the page of :func:`client_root`."""
    import viser

    with serving_page():
        return viser.ViserServer(host=host, port=port, verbose=False)
