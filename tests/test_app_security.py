"""Attacks on the dashboard's server (issue 14), each reproduced against a real server.

* Other web pages: a hostile page served from another port of 127.0.0.1 and opened in headless
  Chromium tries to open the dashboard's websocket (and, if it opened, to set the period below
  the slider's minimum) and to frame the page; a DNS-rebinding name (Chromium resolves
  ``rebind.attacker.test`` to 127.0.0.1) loads the page and connects; a page without the token
  of a token-protected server.
* Hostile clients speaking viser's protocol (a raw ``websockets`` client, messages encoded
  as the page encodes them): attributes other than a widget's value, values out of range or
  not finite, uploads larger than declared or the limit, too many uploads, a client that never
  reads and keeps asking for downloads, a flood of draw clicks.

Servers listen on 127.0.0.1, on free ports, and are stopped by the fixtures. No timing asserts:
wall-clock limits only bound the waits; measured times are printed (``-s``).
"""

from __future__ import annotations

import asyncio
import dataclasses
import http.client
import http.server
import threading
import time
from pathlib import Path

import msgspec
import pytest
import viser
import websockets

from app import security
from app.cli import Dashboard
from pepper_mpc.config import default_config

from .conftest import BROWSER_REQUIRED, CHROMIUM, CHROMIUM_FLAGS, _browser_missing
from .helpers import wait_until

SUBPROTOCOL = f"viser-v{viser.__version__}"
REBIND = "rebind.attacker.test"


def _wait(predicate, timeout: float = 30.0, step: float = 0.02) -> bool:
    return wait_until(predicate, timeout, step)


def _figure(key: str, text: str) -> None:
    print(f"\n[figure] {key}: {text}")


@pytest.fixture
def dash(tmp_path: Path):
    d = Dashboard("127.0.0.1", 0, tmp_path / "presets", default_config(), "default", playing=False)
    d.start()
    d.start_frame_thread()
    yield d
    d.stop()


def _uuid(handle) -> str:
    return handle._impl.uuid


def _encode(kind: str, **fields) -> bytes:
    """A client message as the page sends it: msgpack of its fields and its type name."""
    return msgspec.msgpack.encode({"type": kind, **fields})


def _gui_update(handle, updates: dict) -> bytes:
    return _encode("GuiUpdateMessage", uuid=_uuid(handle), updates=updates)


# ----------------------------------------------------------------------------- browser


@pytest.fixture(scope="module")
def chromium():
    """Headless Chromium that resolves ``rebind.attacker.test`` to 127.0.0.1 (a DNS-rebinding
    attacker's name, after the rebind)."""
    why = _browser_missing()
    if why:
        if BROWSER_REQUIRED:
            pytest.fail(f"PEPPER_MPC_REQUIRE_BROWSER=1 but {why}")
        pytest.skip(why)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(
            executable_path=CHROMIUM,
            headless=True,
            args=[*CHROMIUM_FLAGS, f"--host-resolver-rules=MAP {REBIND} 127.0.0.1"],
        )
        yield b
        b.close()


class _HostilePage:
    """A web page on another port of 127.0.0.1 (another origin), served until stopped."""

    def __init__(self, html: str) -> None:
        body = html.encode()

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 - http.server's name
                self.send_response(200)
                self.send_header("Content-Type", "text/html")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args) -> None:
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def _hijack_html(port: int, payload: bytes) -> str:
    """Open the dashboard's websocket, send ``payload`` once open, count what comes back;
    frame the dashboard's page."""
    data = ",".join(str(b) for b in payload)
    return f"""<!doctype html><html><body><h1>cute cats</h1>
<iframe id="frame" src="http://127.0.0.1:{port}/" width="600" height="400"></iframe>
<script>
window.result = {{opened: false, bytes: 0, closed: false, code: null}};
const ws = new WebSocket("ws://127.0.0.1:{port}/", ["{SUBPROTOCOL}"]);
ws.binaryType = "arraybuffer";
ws.onopen = () => {{ window.result.opened = true; ws.send(new Uint8Array([{data}])); }};
ws.onmessage = (e) => {{ window.result.bytes += e.data.byteLength; }};
ws.onclose = (e) => {{ window.result.closed = true; window.result.code = e.code; }};
</script></body></html>"""


@pytest.mark.browser
def test_a_page_of_another_origin_cannot_connect(chromium, dash) -> None:
    """Cross-site WebSocket hijacking: before the fix the page connected, read the whole
    state (~0.5 MB) and set the period to 0.001 s (below the slider's 0.02)."""
    period = dash.panel.controller.handles[("controller", "period")]
    hostile = _HostilePage(_hijack_html(dash.port, _gui_update(period, {"value": 0.001})))
    context = chromium.new_context()
    try:
        page = context.new_page()
        page.goto(hostile.url)
        page.wait_for_function("() => window.result.closed", timeout=30_000)
        result = page.evaluate("() => window.result")
    finally:
        context.close()
        hostile.stop()
    time.sleep(0.3)
    assert result["opened"] is False and result["bytes"] == 0, result
    assert dash.session.desired_config().controller.period == 0.1
    assert dash.guard.refusals.get("origin", 0) >= 1
    _figure("hijack", f"hostile page's websocket: {result}")


@pytest.mark.browser
def test_frames_of_the_page_are_refused_by_the_browser(chromium, dash) -> None:
    """The page's own headers forbid framing by another site: the frame stays empty."""
    hostile = _HostilePage(
        f'<!doctype html><iframe id="f" src="http://127.0.0.1:{dash.port}/"></iframe>'
    )
    context = chromium.new_context()
    try:
        page = context.new_page()
        page.goto(hostile.url)
        time.sleep(2.0)
        child = next(f for f in page.frames if f is not page.main_frame)
        try:
            text = child.evaluate("() => document.body ? document.body.innerText : ''")
        except Exception as exc:  # noqa: BLE001 - an error page may refuse scripts
            text = f"<{type(exc).__name__}>"
        viser_loaded = child.evaluate("() => window.__viserMutable !== undefined")
    finally:
        context.close()
        hostile.stop()
    assert viser_loaded is False, text
    _figure("framing", f"framed dashboard: url {child.url!r}, viser loaded {viser_loaded}")


@pytest.mark.browser
def test_dns_rebinding_name_is_refused(chromium, dash) -> None:
    """A page reached as ``rebind.attacker.test:PORT`` (the attacker's name, now resolving to
    127.0.0.1) is refused, so its scripts can neither read the page nor connect."""
    context = chromium.new_context()
    try:
        page = context.new_page()
        response = page.goto(f"http://{REBIND}:{dash.port}/")
        status = response.status if response is not None else None
        text = page.inner_text("body")
        connected = page.evaluate("() => window.__viserMutable !== undefined")
    finally:
        context.close()
    assert status == 421, (status, text[:200])
    assert connected is False
    assert dash.guard.refusals.get("host", 0) >= 1
    _figure("rebinding", f"http://{REBIND}:PORT/ -> {status}: {text.strip()!r}")


@pytest.mark.browser
def test_a_token_protected_page_needs_its_token(chromium, tmp_path: Path) -> None:
    """With a token (``--host`` not loopback), the URL without it is refused and the URL
    with it loads and connects (the token then rides in a cookie, websocket included)."""
    d = Dashboard(
        "127.0.0.1",
        0,
        tmp_path / "presets",
        default_config(),
        "default",
        playing=False,
        token="s3cret-token",
    )
    d.start()
    d.start_frame_thread()
    context = chromium.new_context()
    try:
        page = context.new_page()
        refused = page.goto(f"http://127.0.0.1:{d.port}/")
        refused_status = refused.status if refused is not None else None
        page.goto(d.guard.url())
        page.wait_for_function(
            "() => window.__viserMutable && !document.body.innerText.includes('Connecting...')",
            timeout=60_000,
        )
        assert _wait(lambda: len(d.server.get_clients()) >= 1)
    finally:
        context.close()
        d.stop()
    assert refused_status == 403
    assert "?token=s3cret-token" in d.guard.url()
    _figure("token", f"without token -> {refused_status}; with token -> connected")


# ----------------------------------------------------------------------------- raw http


def _get(port: int, host: str, path: str = "/") -> tuple[int, dict]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.request("GET", path, headers={"Host": host})
        response = conn.getresponse()
        response.read()
        return response.status, dict(response.getheaders())
    finally:
        conn.close()


def test_host_names_other_than_the_bound_address_are_refused(dash) -> None:
    port = dash.port
    assert _get(port, f"127.0.0.1:{port}")[0] == 200
    assert _get(port, f"localhost:{port}")[0] == 200
    assert _get(port, f"{REBIND}:{port}")[0] == 421
    assert _get(port, "127.0.0.1:1")[0] == 421  # another port: another origin
    status, headers = _get(port, f"127.0.0.1:{port}")
    assert headers["X-Frame-Options"] == "DENY"
    assert headers["Content-Security-Policy"] == "frame-ancestors 'none'"
    assert headers["X-Content-Type-Options"] == "nosniff"


def test_allowed_host_names_and_wildcard_binds() -> None:
    guard = security.Guard("127.0.0.1", allowed_hosts=("pepper.lab",))
    guard.port = 8080
    assert guard.host_allowed("pepper.lab:8080") and guard.host_allowed("localhost:8080")
    assert not guard.host_allowed("pepper.lab:8081") and not guard.host_allowed("evil:8080")
    wild = security.Guard("0.0.0.0")
    wild.port = 8080
    assert wild.host_allowed("192.168.1.20:8080")  # an IP literal cannot be rebound
    assert not wild.host_allowed(f"{REBIND}:8080")
    assert guard.origin_allowed("http://pepper.lab:8080", "pepper.lab:8080")
    assert not guard.origin_allowed("http://evil:8080", "pepper.lab:8080")
    assert not guard.origin_allowed(None, "pepper.lab:8080")
    assert not guard.origin_allowed("null", "pepper.lab:8080")


# ----------------------------------------------------------------------------- raw websocket


class _Client:
    """A raw websocket client of the dashboard in a thread of its own (asyncio inside)."""

    def __init__(self, port: int, origin: str | None = None, read: bool = True) -> None:
        self.port = port
        self.origin = origin or f"http://127.0.0.1:{port}"
        self.read = read
        self.received = 0
        self.frames = 0
        self.loop = asyncio.new_event_loop()
        self.ws = None
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()
        self._call(self._connect())

    def _call(self, coro, timeout: float = 30.0):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    async def _connect(self) -> None:
        self.ws = await websockets.connect(
            f"ws://127.0.0.1:{self.port}/",
            subprotocols=[SUBPROTOCOL],
            origin=self.origin,
            max_size=None,
            max_queue=None if self.read else 1,
        )
        if self.read:
            self.loop.create_task(self._reader())
        await self.ws.send(
            _encode(
                "ViewerCameraMessage",
                wxyz=(1.0, 0.0, 0.0, 0.0),
                position=(0.0, -3.0, 2.0),
                fov=1.0,
                near=0.01,
                far=100.0,
                image_height=800,
                image_width=1200,
                look_at=(0.0, 0.0, 0.0),
                up_direction=(0.0, 0.0, 1.0),
            )
        )

    async def _reader(self) -> None:
        try:
            async for frame in self.ws:
                self.frames += 1
                self.received += len(frame)
        except Exception as exc:  # noqa: BLE001 - recorded for the test
            self.error = exc

    def send(self, *messages: bytes) -> None:
        async def go() -> None:
            for m in messages:
                await self.ws.send(m)

        self._call(go(), timeout=120.0)

    def close(self) -> None:
        async def go() -> None:
            if self.ws is not None:
                self.ws.transport.abort() if not self.read else await self.ws.close()

        try:
            self._call(go(), timeout=10.0)
        finally:
            self.loop.call_soon_threadsafe(self.loop.stop)
            self._thread.join(5)


@pytest.fixture
def client(dash):
    c = _Client(dash.port)
    assert _wait(lambda: len(dash.server.get_clients()) >= 1)
    yield c
    c.close()


def test_a_websocket_from_another_origin_is_refused(dash) -> None:
    with pytest.raises(websockets.exceptions.InvalidStatus) as info:
        _Client(dash.port, origin="http://127.0.0.1:1")
    assert info.value.response.status_code == 403


def test_only_a_widget_value_is_accepted_and_the_loop_survives(dash, client) -> None:
    """``{props: "x"}`` on the Pause button made the next frame raise and the process exit;
    overwriting a button's callback list disabled Save preset for every tab."""
    frames = dash.frames
    save = next(
        h for h in dash.server.gui._gui_input_handle_from_uuid.values() if h.label == "Save preset"
    )
    callbacks = list(save._impl.update_cb)
    client.send(
        _gui_update(dash.panel.play, {"props": "x"}),
        _gui_update(save, {"update_cb": []}),
        _gui_update(save, {"value": True, "removed": True}),
    )
    assert _wait(lambda: dash.frames > frames + 10)
    assert dash.frame_errors == 0
    assert dash.panel.play.label in ("Play", "Pause")
    assert save._impl.update_cb == callbacks and not save._impl.removed
    assert dash.guard.refusals.get("GuiUpdateMessage", 0) >= 3


def test_values_out_of_range_or_not_finite_are_refused_and_put_back(dash, client) -> None:
    """A log10 weight at 1e308 overflowed ``10 ** x`` (exit 1); an integer slider at 1e308
    was stored and broadcast, and no page could decode the state again; period 0.001 (below
    the slider's 0.02) made the loop take minutes per period."""
    alpha1 = dash.panel.weights.handles[("weights", "alpha1")]
    horizon = dash.panel.controller.handles[("controller", "horizon")]
    period = dash.panel.controller.handles[("controller", "period")]
    before = dash.session.desired_config()
    shown = (alpha1.value, horizon.value, period.value)
    received = client.received
    client.send(
        _gui_update(alpha1, {"value": 1e308}),
        _gui_update(alpha1, {"value": float("nan")}),
        _gui_update(horizon, {"value": 1e308}),
        _gui_update(horizon, {"value": 20.5}),
        _gui_update(horizon, {"value": 201}),  # the slider ends at 200 (issue 15)
        _gui_update(period, {"value": 0.001}),
        _gui_update(period, {"value": "0.1"}),
        _gui_update(dash.panel.compare, {"value": 1}),
        _gui_update(dash.panel.scenario, {"value": "../../etc"}),
        _gui_update(dash.panel.preset_name, {"value": "x" * 100_000}),
    )
    assert _wait(lambda: dash.guard.refusals.get("GuiUpdateMessage", 0) >= 10)
    assert _wait(lambda: client.received > received)  # the values put back
    time.sleep(0.3)
    assert dash.session.desired_config() == before
    assert (alpha1.value, horizon.value, period.value) == shown
    # The state still encodes: a new page gets it whole.
    other = _Client(dash.port)
    try:
        assert _wait(lambda: other.received > 100_000)
        assert other.error is None
    finally:
        other.close()
    # And a good value is applied.
    client.send(_gui_update(alpha1, {"value": 2.0}))
    assert _wait(lambda: dash.session.desired_config().weights.alpha1 == pytest.approx(100.0))
    assert dash.frame_errors == 0


def test_share_url_and_other_unused_messages_are_dropped(dash, client) -> None:
    """ShareUrlRequest would open a public tunnel to the dashboard."""
    client.send(_encode("ShareUrlRequest"), b"\x00garbage", _encode("NoSuchMessage", x=1))
    assert _wait(lambda: dash.guard.refusals.get("message type", 0) >= 1)
    assert _wait(lambda: dash.guard.refusals.get("frame", 0) >= 2)
    assert dash.server._share_tunnel is None
    frames = dash.frames
    assert _wait(lambda: dash.frames > frames + 5)  # connection and loop alive


def _upload_start(dash, transfer: str, size: int, parts: int) -> bytes:
    return _encode(
        "FileTransferStartUpload",
        source_component_uuid=_uuid(dash.panel.upload),
        transfer_uuid=transfer,
        filename="p.yaml",
        mime_type="text/yaml",
        part_count=parts,
        size_bytes=size,
    )


def _upload_part(dash, transfer: str, index: int, content: bytes) -> bytes:
    return _encode(
        "FileTransferPart",
        source_component_uuid=_uuid(dash.panel.upload),
        transfer_uuid=transfer,
        part_index=index,
        content=content,
    )


def test_uploads_are_bounded_as_their_parts_arrive(dash, client) -> None:
    """The parts of a transfer that never completes were kept without limit (1 GB in 22 s)."""
    states = dash.server.gui._current_file_upload_states
    limit = security.Limits().max_upload_bytes
    chunk = b"#" * (512 * 1024)
    client.send(
        _upload_start(dash, "big", 10**9, 2000),  # declared over the limit
        _upload_start(dash, "liar", 1000, 10),  # declared small, sent big
        *[_upload_part(dash, "liar", i, chunk) for i in range(10)],
        *[_upload_part(dash, "big", i, chunk) for i in range(10)],
    )
    assert _wait(lambda: dash.guard.refusals.get("FileTransferPart", 0) >= 20)
    held = sum(sum(len(p) for p in s["parts"].values()) for s in list(states.values()))
    assert held <= limit and "big" not in states and "liar" not in states
    # At most two uploads in flight per client.
    client.send(*[_upload_start(dash, f"t{i}", 100, 2) for i in range(5)])
    assert _wait(lambda: dash.guard.refusals.get("FileTransferStartUpload", 0) >= 4)
    assert len(states) == 2
    _figure("uploads", f"held {held} bytes after 10 MB of parts; in flight {len(states)} of 5")


def test_a_client_that_never_reads_has_a_bounded_download_queue(dash, monkeypatch) -> None:
    """300 presses of Download run CSV by a page that reads nothing grew memory linearly
    (111 MB). Here each CSV is 400 kB (120 MB in all). (The raw client, in this process,
    still buffers the frames it received before it stopped reading.)"""
    csv = "t,x\n" + "0.0,1.0\n" * 50_000
    monkeypatch.setattr(dash.session, "csv", lambda ghost=False: csv)
    said: list[str] = []
    say = dash.panel.say
    monkeypatch.setattr(
        dash.panel, "say", lambda text, error=False, event=None: (said.append(text), say(text))
    )
    seen: list[int] = []  # what each press found queued
    measure = security.queued_download_bytes
    monkeypatch.setattr(
        security, "queued_download_bytes", lambda c: seen.append(measure(c)) or seen[-1]
    )
    button = next(
        h
        for h in dash.server.gui._gui_input_handle_from_uuid.values()
        if h.label == "Download run CSV"
    )
    lazy = _Client(dash.port, read=False)
    try:
        assert _wait(lambda: len(dash.server.get_clients()) >= 1)
        handle = next(iter(dash.server.get_clients().values()))
        queued = []
        for _ in range(6):
            lazy.send(*[_gui_update(button, {"value": True}) for _ in range(50)])
            time.sleep(0.5)
            queued.append(measure(handle))
    finally:
        lazy.close()
    limit = security.Limits().max_queued_download_bytes
    refused = sum("download refused" in text for text in said)
    assert max(queued + seen) <= limit + len(csv)
    assert refused > 0
    _figure(
        "download_queue",
        f"300 presses x {len(csv)} bytes by a page that reads nothing: at most "
        f"{max(queued + seen)} bytes queued in the server (limit {limit}), {refused} of "
        f"{len(seen)} downloads refused",
    )


def test_a_flood_of_draw_clicks_is_rate_limited(dash, client) -> None:
    """10,000 clicks in 0.1 s starved the loop for about 5 minutes."""
    client.send(_gui_update(dash.panel.draw_mode, {"value": True}))
    assert _wait(lambda: dash.panel._draw_callback is not None)
    before = len(dash.session.desired_config().path.waypoints)
    click = _encode(
        "ScenePointerMessage",
        event_type="click",
        ray_origin=(1.0, 1.0, 3.0),
        ray_direction=(0.0, 0.0, -1.0),
        screen_pos=((0.5, 0.5),),
        modifier=None,
    )
    start = time.monotonic()
    client.send(*([click] * 10_000))
    sent = time.monotonic() - start
    dash.session.reset()
    dash.session.play()
    t0 = time.monotonic()
    assert _wait(lambda: dash.session.snapshot().time > 1.0, timeout=60.0)
    resumed = time.monotonic() - t0
    added = len(dash.session.desired_config().path.waypoints) - before
    limits = security.Limits()
    assert added <= limits.click_burst + limits.click_rate * (sent + 1.0)
    _figure(
        "draw_flood",
        f"10,000 clicks sent in {sent:.2f} s: {added} waypoints added; the loop ran 1 s "
        f"of simulation {resumed:.2f} s after",
    )


def test_markdown_escaping() -> None:
    shown = security.escape_markdown("<img src=x onerror=alert(1)> [a](http://e) **b**\n# h")
    assert "<" not in shown and ">" not in shown and "\n" not in shown
    assert "\\[a\\]\\(http:\u2060//e\\)" in shown and "\\*\\*b\\*\\*" in shown
    assert "a@\u2060evil" in security.escape_markdown("a@evil")  # no mailto: link
    assert len(security.escape_markdown("x" * 10_000)) == 297 + len("\\.") * 3
    assert "www\u2060\\.e" in security.escape_markdown("www.e")


def test_another_viser_version_is_refused(monkeypatch) -> None:
    monkeypatch.setattr(viser, "__version__", "9.9.9")
    with pytest.raises(RuntimeError, match="viser==1.1.1"):
        security.install()


def test_limits_are_a_frozen_dataclass() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        security.Limits().max_upload_bytes = 1  # type: ignore[misc]


# ----------------------------------------------------------------------------- real time


def test_the_server_refuses_periods_below_the_page_range() -> None:
    """Horizon 200 at T = 1 ms (both accepted by the library) took 163 s per period and
    starved the server; a preset or an upload is held to the page's minimum period."""
    from app.backend import MIN_PERIOD, Session
    from pepper_mpc.config import config_from_dict
    from pepper_mpc.errors import ConfigError

    session = Session(default_config(), playing=False)
    with pytest.raises(ConfigError, match="controller.period"):
        session.update_config({"controller": {"horizon": 200, "period": 0.001}})
    heavy = config_from_dict({"controller": {"period": 0.001}}, "upload.yaml")
    with pytest.raises(ConfigError, match="at least"):
        session.set_config(heavy)
    assert session.desired_config().controller.period == 0.1 >= MIN_PERIOD


def test_a_loop_that_cannot_keep_up_rests_says_so_and_pauses(monkeypatch) -> None:
    """Periods whose work overruns: the loop rests between them (the server's threads run),
    reports the real-time factor it reaches, and pauses with a message when one period's
    work stays over the guard's limit."""
    from app import backend

    work = 0.12
    original = backend.Lane.advance

    def slow_advance(self):
        time.sleep(work)
        original(self)

    monkeypatch.setattr(backend.Lane, "advance", slow_advance)
    session = backend.Session(default_config(), playing=False)
    session.realtime = security.RealTimeGuard(max_work=10.0)
    session.set_sim_speed(8.0)  # asks 0.0125 s per period; each takes >= 0.12 s
    rests: list[float] = []
    after = session.realtime.after_period

    def recording(w):
        rest, pause = after(w)
        rests.append(rest)
        return rest, pause

    session.realtime.after_period = recording
    session.start()
    try:
        session.play()
        assert _wait(lambda: "cannot keep up" in session.snapshot().lag, timeout=60.0)
        lagging = session.snapshot()
        assert all(r >= 0.5 * work for r in rests), rests
        # A limit of 0.1 s of work per period: three slow periods in a row pause the loop.
        session.realtime = security.RealTimeGuard(max_work=0.1)
        assert _wait(lambda: not session.snapshot().playing, timeout=60.0)
        paused = session.snapshot()
        assert paused.message.startswith("Paused: one control period took")
        session.play()
        assert _wait(lambda: session.snapshot().playing, timeout=30.0)
    finally:
        session.stop()
    _figure(
        "realtime",
        f"x8 asked, {work} s of work per period: rests {min(rests):.3f}..{max(rests):.3f} s, "
        f"real-time factor {lagging.main.numbers.rtf:.2f}; status says {lagging.lag!r}; "
        f"then paused: {paused.message!r}",
    )


def test_heavy_settings_within_the_ranges_leave_the_page_responsive(dash) -> None:
    """N = 100, T = 0.02 s, dynamic plant, compare on, 4x (the page's own ranges): the real-
    time factor was 0.04, the page froze and a Reset took 20 s to show. Measured here: the
    page's HTML while the loop works, the time a Reset and a Pause take to act; the loop
    either runs (slower than asked, and says so) or pauses itself with a message."""
    session = dash.session
    session.update_config(
        {"controller": {"horizon": 100, "period": 0.02}, "sim": {"kind": "dynamic"}}
    )
    session.set_compare(session.desired_config(), preset="heavy")
    session.set_sim_speed(4.0)
    session.play()

    def running_or_guarded() -> bool:
        snap = session.snapshot()
        return snap.time > 0.05 or snap.message.startswith("Paused: one control period")

    assert _wait(running_or_guarded, timeout=120.0)
    session.play()  # again, if the guard paused it
    pages = []
    for _ in range(3):
        t0 = time.monotonic()
        status, _ = _get(dash.port, f"127.0.0.1:{dash.port}")
        pages.append(time.monotonic() - t0)
        assert status == 200
    t0 = time.monotonic()
    session.reset()
    assert _wait(lambda: session.snapshot().time < 0.05, timeout=60.0)
    reset = time.monotonic() - t0
    session.play()
    before = session.snapshot().time
    assert _wait(lambda: session.snapshot().time > before or not session.snapshot().playing, 60)
    t0 = time.monotonic()
    session.pause()
    last, still = session.snapshot().seq, time.monotonic()
    while time.monotonic() - still < 1.0 and time.monotonic() - t0 < 60:
        if session.snapshot().seq != last:
            last, still = session.snapshot().seq, time.monotonic()
        time.sleep(0.01)
    pause = still - t0
    snap = session.snapshot()
    assert not snap.playing
    _figure(
        "heavy",
        f"N=100 T=0.02 dynamic compare x4: page HTML in {min(pages):.2f}..{max(pages):.2f} s "
        f"while the loop works, reset shown after {reset:.2f} s, last period {pause:.2f} s "
        f"after Pause; rtf {session.real_time_factor():.2f}, missed "
        f"{session.missed_deadlines}, last period's work {session.realtime.last_work:.2f} s; "
        f"message {snap.message!r}",
    )


@pytest.mark.browser
def test_an_uploaded_file_name_is_shown_as_text(chromium, dash, tmp_path: Path) -> None:
    """Uploaded file names were rendered as HTML/Markdown in every tab (remote images, links
    and forms appeared)."""
    from pepper_mpc.config import dump_config

    name = '<img id="injected" src="x">[link](mailto:a@evil.test) **bold**.yaml'
    upload = tmp_path / name
    upload.write_text(dump_config(default_config()))
    context = chromium.new_context()
    try:
        page = context.new_page()
        page.set_default_timeout(60_000)
        page.goto(f"http://127.0.0.1:{dash.port}/")
        page.wait_for_function(
            "() => window.__viserMutable && !document.body.innerText.includes('Connecting...')"
        )
        with page.expect_file_chooser() as chooser:
            page.get_by_role("button", name="Upload YAML").click()
        chooser.value.set_files(str(upload))
        assert _wait(lambda: "Loaded" in dash.panel.message.content, timeout=60.0)
        page.wait_for_function("() => document.body.innerText.includes('evil.test')")
        injected = page.evaluate(
            "() => [!!document.getElementById('injected'),"
            " !!document.querySelector('a[href^=\"mailto\"]')]"
        )
        shown = page.inner_text("body").replace("\u2060", "")
    finally:
        context.close()
    assert injected == [False, False]
    assert '<img id="injected" src="x">[link](mailto:a@evil.test) **bold**' in shown
    _figure("names", f"uploaded name shown as text: {dash.panel.message.content!r}")
