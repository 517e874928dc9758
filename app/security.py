"""The dashboard's defences against other web pages and hostile clients (issue 14).

viser 1.1.1 checks neither the ``Origin`` nor the ``Host`` of a request, and applies whatever
a client sends to the state of a widget (any attribute, any value, any size). A page the user
has open in another tab can therefore drive the dashboard (cross-site WebSocket hijacking, DNS
rebinding), and one message can break the page or the process. The defences live here, in the
project's layer, at two points of viser's websocket server (``viser.infra._infra``), both
installed by :func:`make_server` and both inert for servers it did not build:

* **The handshake.** The ``websockets.asyncio.server.serve`` that viser calls is wrapped so that
  its ``process_request`` first runs :meth:`Guard.refusal`: a request whose ``Host`` is not the
  bound address (or a name given with ``--allow-host``) is refused, a websocket upgrade whose
  ``Origin`` is not the page's own origin is refused, and when a token is set (``--host`` not
  loopback) every request needs it (``?token=`` in the URL, then a cookie). Every page gets
  headers that forbid framing by other sites and MIME sniffing. Frames above
  :attr:`Limits.max_frame_bytes` close the connection.
* **The incoming messages.** viser's per-connection receive loop (``_message_consumer``) is
  replaced by :func:`_guarded_consumer`, which hands a message to viser only when
  :meth:`Guard.admit` accepts it: only message types the page needs; for a widget, only its
  ``value``, of the widget's type, finite and within its range (a refused value is put back on
  the sender's page); uploads bounded in size as their parts arrive and in number per client;
  clicks and drags rate-limited per client. A message that cannot even be decoded is dropped.

The wrapped functions are private to viser, so the defences are written for one version
(:data:`VISER_VERSION`, pinned in ``pyproject.toml``): :func:`install` refuses any other.

Also here: :func:`send_download` (a bounded per-client queue of downloads) and
:func:`escape_markdown` (user strings shown by the page).
"""

from __future__ import annotations

import dataclasses
import hmac
import http
import ipaddress
import logging
import math
import re
import secrets
import socket
import threading
import time
import types
import weakref
from collections.abc import Sequence
from http.cookies import SimpleCookie
from typing import Any
from urllib.parse import parse_qs, urlsplit

from pepper_mpc.config import MAX_PRESET_BYTES
from pepper_mpc.errors import PepperMPCError

from .cli import is_loopback

#: The viser version whose private server functions are wrapped here.
VISER_VERSION = "1.1.1"

log = logging.getLogger("pepper_mpc.dashboard.security")


class RefusedError(PepperMPCError):
    """A request of a client was refused by the dashboard's limits (the message says why)."""


@dataclasses.dataclass(frozen=True)
class Limits:
    """Bounds on what one client may send or have queued.

    Rates are per client: a token bucket of ``burst`` messages refilled at ``rate`` per second.
    """

    #: Largest websocket frame accepted (bytes); a larger one closes the connection. The
    #: page sends uploads in parts well below this.
    max_frame_bytes: int = 2 * 1024 * 1024
    #: Largest upload (bytes): a preset file.
    max_upload_bytes: int = MAX_PRESET_BYTES
    #: Largest number of parts an upload may declare.
    max_upload_parts: int = 64
    #: Uploads in flight per client, and in total.
    uploads_per_client: int = 2
    uploads_in_total: int = 8
    #: Bytes of downloads waiting to be sent to one client (a client that does not read).
    max_queued_download_bytes: int = 8 * 1024 * 1024
    #: Longest text a text field accepts (characters).
    max_text_chars: int = 256
    #: Widget updates (sliders, buttons, ...) per second per client, and their burst.
    gui_rate: float = 100.0
    gui_burst: int = 200
    #: Clicks in the 3D view per second per client (draw mode adds one waypoint each).
    click_rate: float = 10.0
    click_burst: int = 20
    #: Gizmo drags per second per client.
    drag_rate: float = 60.0
    drag_burst: int = 120


def install() -> None:
    """Wrap viser's server functions (idempotent). Refuses a viser other than the one the
    defences were written for."""
    import viser
    import viser.infra._infra as infra

    if viser.__version__ != VISER_VERSION:
        raise RuntimeError(
            f"the dashboard's defences were written for viser {VISER_VERSION}, "
            f"found viser {viser.__version__}; install viser=={VISER_VERSION}"
        )
    with _INSTALL_LOCK:
        if getattr(infra, "_pepper_mpc_guarded", False):
            return
        original_serve = infra.websockets.asyncio.server.serve
        original_consumer = infra._message_consumer

        def serve(handler, host=None, port=None, **kwargs):
            guard = _BUILDING.guard
            if guard is None:
                return original_serve(handler, host, port, **kwargs)
            kwargs["process_request"] = guard.wrap_process_request(kwargs.get("process_request"))
            kwargs["max_size"] = guard.limits.max_frame_bytes
            return original_serve(handler, host, port, **kwargs)

        async def consumer(websocket, handle_message, message_class) -> None:
            guard = _GUARD_OF.get(websocket)
            if guard is None:
                return await original_consumer(websocket, handle_message, message_class)
            return await _guarded_consumer(guard, websocket, handle_message, message_class)

        # viser's infra module reaches `serve` as `websockets.asyncio.server.serve`: give that
        # module (only) a view of `websockets` whose `serve` is wrapped.
        ws = infra.websockets
        infra.websockets = types.SimpleNamespace(
            asyncio=types.SimpleNamespace(
                server=types.SimpleNamespace(
                    serve=serve, ServerConnection=ws.asyncio.server.ServerConnection
                )
            ),
            datastructures=ws.datastructures,
            exceptions=ws.exceptions,
        )
        infra._message_consumer = consumer
        infra._pepper_mpc_guarded = True


_INSTALL_LOCK = threading.Lock()
#: The guard of the server being built (viser binds in ``ViserServer.__init__``).
_BUILDING = types.SimpleNamespace(guard=None, lock=threading.Lock())
#: The guard of each accepted websocket connection.
_GUARD_OF: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def make_server(guard: Guard, port: int):
    """A ``viser.ViserServer`` on ``guard.host``:``port`` defended by ``guard``."""
    import viser

    install()
    with _BUILDING.lock:
        _BUILDING.guard = guard
        try:
            server = viser.ViserServer(host=guard.host, port=port, verbose=False)
        finally:
            _BUILDING.guard = None
    guard.attach(server)
    return server


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name.strip("[]"))
        return True
    except ValueError:
        return False


#: Headers of every HTTP response: no framing by other sites, no MIME sniffing, no referrer
#: (the URL may hold the token), no cache (the page may hold the token).
PAGE_HEADERS = {
    "X-Frame-Options": "DENY",
    "Content-Security-Policy": "frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cross-Origin-Opener-Policy": "same-origin",
    "Cross-Origin-Resource-Policy": "same-origin",
    "Cache-Control": "no-store",
}


class Guard:
    """What the dashboard's server accepts: hosts, origins, token, and client messages.

    Args:
        host: the address the server binds to.
        allowed_hosts: other names the page may be reached by (``--allow-host``), e.g. the
            machine's DNS name behind a firewall.
        token: secret every request must carry (``?token=``, then a cookie); ``None``: none
            (loopback only). :func:`new_token` makes one.
        limits: bounds on client messages.
    """

    def __init__(
        self,
        host: str,
        allowed_hosts: Sequence[str] = (),
        token: str | None = None,
        limits: Limits | None = None,
    ) -> None:
        self.host = host
        self.token = token
        self.limits = limits or Limits()
        names = {host.lower().strip("[]")}
        if is_loopback(host):
            names |= {"localhost", "127.0.0.1", "::1"}
        names |= {n.lower().strip("[]") for n in allowed_hosts}
        self.wildcard = host in ("0.0.0.0", "::", "")
        if self.wildcard:
            names |= {"localhost", "127.0.0.1", "::1", socket.gethostname().lower()}
        self.names = frozenset(names)
        self.port = 0
        self.server: Any = None
        self.refusals: dict[str, int] = {}
        self._lock = threading.Lock()

    @staticmethod
    def new_token() -> str:
        return secrets.token_urlsafe(24)

    def attach(self, server: Any) -> None:
        self.server = server
        self.port = server.get_port()

    @property
    def cookie_name(self) -> str:
        return f"pepper_mpc_token_{self.port}"

    def url(self, shown_host: str | None = None) -> str:
        """The page's URL (with the token when there is one)."""
        host = shown_host or ("127.0.0.1" if self.wildcard else self.host)
        host = f"[{host}]" if ":" in host else host
        query = f"?token={self.token}" if self.token else ""
        return f"http://{host}:{self.port}/{query}"

    # ----------------------------------------------------------------- handshake

    def host_allowed(self, host_header: str) -> bool:
        """Whether a ``Host`` header names this server: an allowed name (or, on a wildcard
        bind, any IP address, which DNS rebinding cannot produce) with the bound port."""
        try:
            parts = urlsplit("//" + host_header)
            name, port = (parts.hostname or ""), parts.port
        except ValueError:
            return False
        if port is None:
            port = 80
        if port != self.port:
            return False
        return name in self.names or (self.wildcard and _is_ip(name))

    def origin_allowed(self, origin: str | None, host_header: str) -> bool:
        """Whether a websocket's ``Origin`` is the page's own (same host and port)."""
        if not origin:
            return False
        try:
            parts = urlsplit(origin)
        except ValueError:
            return False
        return parts.scheme in ("http", "https") and parts.netloc.lower() == host_header.lower()

    def _token_given(self, request: Any) -> tuple[bool, bool]:
        """(authorised, by the URL's query)."""
        if self.token is None:
            return True, False
        query = parse_qs(urlsplit(request.path).query)
        for value in query.get("token", []):
            if hmac.compare_digest(value.encode(), self.token.encode()):
                return True, True
        cookie = SimpleCookie()
        try:
            cookie.load(request.headers.get("Cookie", ""))
        except Exception:  # noqa: BLE001 - a malformed cookie is no token
            return False, False
        morsel = cookie.get(self.cookie_name)
        if morsel is not None and hmac.compare_digest(morsel.value.encode(), self.token.encode()):
            return True, False
        return False, False

    def refusal(self, request: Any) -> tuple[http.HTTPStatus, str] | None:
        """Why ``request`` is refused (status and text), or None to serve it."""
        headers = request.headers
        host = headers.get("Host", "")
        if not self.host_allowed(host):
            return self._refuse("host", http.HTTPStatus.MISDIRECTED_REQUEST, host)
        authorised, _ = self._token_given(request)
        if not authorised:
            return self._refuse("token", http.HTTPStatus.FORBIDDEN, request.path.split("?")[0])
        if headers.get("Upgrade", "").lower() == "websocket":
            origin = headers.get("Origin")
            if not self.origin_allowed(origin, host):
                return self._refuse("origin", http.HTTPStatus.FORBIDDEN, str(origin))
        return None

    def _refuse(self, kind: str, status: http.HTTPStatus, detail: str) -> tuple:
        self._count(kind, detail)
        texts = {
            "host": "This server does not answer to that host name.",
            "token": "Open the URL printed by `pepper-mpc dashboard` (it holds the token).",
            "origin": "Connections from other sites are refused.",
        }
        return status, texts[kind] + "\n"

    def _count(self, kind: str, detail: str = "") -> None:
        with self._lock:
            n = self.refusals[kind] = self.refusals.get(kind, 0) + 1
        if n <= 10 or n % 1000 == 0:
            log.warning("refused (%s, #%d): %s", kind, n, _clip(detail))

    def wrap_process_request(self, inner: Any):
        """viser's ``process_request`` behind :meth:`refusal`, with :data:`PAGE_HEADERS`."""

        def process_request(connection: Any, request: Any) -> Any:
            refused = self.refusal(request)
            if refused is not None:
                response = connection.respond(*refused)
                response.headers.update(PAGE_HEADERS)
                return response
            is_upgrade = request.headers.get("Upgrade", "").lower() == "websocket"
            if is_upgrade:
                _GUARD_OF[connection] = self
                return None
            response = inner(connection, request) if inner is not None else None
            if response is not None:
                for key, value in PAGE_HEADERS.items():
                    response.headers[key] = value
                if self.token is not None and self._token_given(request)[1]:
                    response.headers["Set-Cookie"] = (
                        f"{self.cookie_name}={self.token}; Path=/; HttpOnly; SameSite=Strict"
                    )
            return response

        return process_request

    # ----------------------------------------------------------------- messages

    def admit(self, client: ClientState, message: Any) -> bool:
        """Whether to hand ``message`` from ``client`` to viser (a refusal is counted, and a
        refused widget value is put back on the client's page)."""
        from viser import _messages as m

        name = type(message).__name__
        check = _CHECKS.get(name)
        if check is None:
            self._count("message type", name)
            return False
        try:
            why = check(self, client, message)
        except Exception as exc:  # noqa: BLE001 - a check that cannot decide refuses
            why = f"{type(exc).__name__}"
        if why:
            self._count(name, why)
            if isinstance(message, m.GuiUpdateMessage):
                self._put_back(client, message.uuid)
            return False
        return True

    def _handle(self, client: ClientState, uuid: Any) -> Any:
        if not isinstance(uuid, str) or self.server is None:
            return None
        handle = self.server.gui._gui_input_handle_from_uuid.get(uuid)
        if handle is None and client.client_id is not None:
            own = self.server._connected_clients.get(client.client_id)
            if own is not None:
                handle = own.gui._gui_input_handle_from_uuid.get(uuid)
        return handle

    def _put_back(self, client: ClientState, uuid: Any) -> None:
        """Show the widget's server-side value again on the page that sent a refused one."""
        from viser import _messages as m
        from viser._gui_handles import GuiButtonHandle, GuiUploadButtonHandle

        handle = self._handle(client, uuid)
        if handle is None or isinstance(handle, (GuiButtonHandle, GuiUploadButtonHandle)):
            return
        own = self.server._connected_clients.get(client.client_id)
        if own is not None:
            own._websock_connection.queue_message(
                m.GuiUpdateMessage(uuid, {"value": handle._impl.value})
            )

    def uploads_in_flight(self) -> int:
        return sum(len(c.uploads) for c in list(_CLIENTS.values()) if c.guard is self)


# ----------------------------------------------------------------------------- receive loop


class _Bucket:
    """A token bucket: ``burst`` tokens refilled at ``rate`` per second."""

    def __init__(self, rate: float, burst: int) -> None:
        self.rate, self.burst = rate, float(burst)
        self.tokens = float(burst)
        self.stamp = time.monotonic()

    def take(self) -> bool:
        now = time.monotonic()
        self.tokens = min(self.burst, self.tokens + (now - self.stamp) * self.rate)
        self.stamp = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


@dataclasses.dataclass
class _Upload:
    source: str
    declared: int
    part_count: int
    received: int = 0
    parts: int = 0


class ClientState:
    """What the guard tracks of one connection: its id, rate buckets, uploads in flight."""

    def __init__(self, guard: Guard, client_id: int | None) -> None:
        limits = guard.limits
        self.guard = guard
        self.client_id = client_id
        self.gui = _Bucket(limits.gui_rate, limits.gui_burst)
        self.clicks = _Bucket(limits.click_rate, limits.click_burst)
        self.drags = _Bucket(limits.drag_rate, limits.drag_burst)
        self.uploads: dict[str, _Upload] = {}


#: The state of each guarded connection (dropped with the connection).
_CLIENTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


async def _guarded_consumer(guard: Guard, websocket: Any, handle_message: Any, message_class):
    """viser's receive loop, with every message through :meth:`Guard.admit`."""
    client_id = None
    if guard.server is not None:
        live = guard.server._websock_server._live_connections
        client_id = next((cid for cid, conn in list(live.items()) if conn is websocket), None)
    client = ClientState(guard, client_id)
    _CLIENTS[websocket] = client
    try:
        while True:
            raw = await websocket.recv()
            if not isinstance(raw, bytes):
                guard._count("frame", "text frame")
                continue
            try:
                message = message_class.deserialize(raw)
            except Exception as exc:  # noqa: BLE001 - undecodable: dropped, connection kept
                guard._count("frame", f"undecodable ({type(exc).__name__})")
                continue
            if guard.admit(client, message):
                handle_message(message)
    finally:
        _drop_uploads(guard, client)


def _drop_uploads(guard: Guard, client: ClientState, only: str | None = None) -> None:
    """Forget uploads in flight of ``client`` (all, or transfer ``only``), here and in viser."""
    for transfer in [only] if only is not None else list(client.uploads):
        client.uploads.pop(transfer, None)
        if guard.server is not None:
            guard.server.gui._current_file_upload_states.pop(transfer, None)


# ----------------------------------------------------------------------------- checks
#
# Each check returns "" to accept a message, or why it refuses it.


def _finite(value: Any, depth: int = 0) -> bool:
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return True
    if isinstance(value, (int, float)):
        try:
            return math.isfinite(float(value))
        except OverflowError:
            return False
    if isinstance(value, (list, tuple)) and depth < 3:
        return all(_finite(v, depth + 1) for v in value)
    return False


def _fields_finite(message: Any) -> str:
    for f in dataclasses.fields(message):
        if not _finite(getattr(message, f.name)):
            return f"{f.name} not finite"
    return ""


def _check_camera(guard: Guard, client: ClientState, message: Any) -> str:
    return _fields_finite(message)


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        v = float(value)
    except OverflowError:
        return None
    return v if math.isfinite(v) else None


def widget_value_refusal(handle: Any, value: Any, limits: Limits | None = None) -> str:
    """Why a client may not set ``handle``'s value to ``value`` ("" if it may): of the widget's
    type, finite, within its range, one of its options."""
    from viser._gui_handles import (
        GuiButtonGroupHandle,
        GuiButtonHandle,
        GuiCheckboxHandle,
        GuiDropdownHandle,
        GuiNumberHandle,
        GuiSliderHandle,
        GuiTextHandle,
    )

    limits = limits or Limits()
    if isinstance(handle, (GuiSliderHandle, GuiNumberHandle)):
        v = _number(value)
        if v is None:
            return "not a finite number"
        lo, hi = handle.min, handle.max
        span = (hi - lo) if lo is not None and hi is not None else 1.0
        tol = 1e-9 * max(1.0, abs(span))
        if (lo is not None and v < lo - tol) or (hi is not None and v > hi + tol):
            return f"outside [{lo}, {hi}]"
        if type(handle._impl.value) is int and not v.is_integer():
            return "not an integer"
        return ""
    if isinstance(handle, GuiCheckboxHandle):
        return "" if isinstance(value, bool) else "not a boolean"
    if isinstance(handle, (GuiDropdownHandle, GuiButtonGroupHandle)):
        return "" if isinstance(value, str) and value in handle.options else "not an option"
    if isinstance(handle, GuiTextHandle):
        if not isinstance(value, str):
            return "not a string"
        return "" if len(value) <= limits.max_text_chars else "too long"
    if isinstance(handle, GuiButtonHandle):
        return "" if isinstance(value, bool) else "not a boolean"
    return f"{type(handle).__name__} takes no value from clients"


def _check_gui_update(guard: Guard, client: ClientState, message: Any) -> str:
    updates = message.updates
    if not isinstance(updates, dict) or set(updates) != {"value"}:
        keys = list(updates)[:4] if isinstance(updates, dict) else type(updates).__name__
        return f"only 'value' may change, got {keys}"
    handle = guard._handle(client, message.uuid)
    if handle is None:
        return "no such widget"
    if not client.gui.take():
        return "rate"
    return widget_value_refusal(handle, updates["value"], guard.limits)


def _check_upload_start(guard: Guard, client: ClientState, message: Any) -> str:
    from viser._gui_handles import GuiUploadButtonHandle

    limits = guard.limits
    handle = guard._handle(client, message.source_component_uuid)
    if not isinstance(handle, GuiUploadButtonHandle):
        return "not an upload button"
    size, parts = message.size_bytes, message.part_count
    if not (isinstance(size, int) and 0 <= size <= limits.max_upload_bytes):
        return f"declared size {_clip(str(size))} over {limits.max_upload_bytes} bytes"
    if not (isinstance(parts, int) and 0 <= parts <= limits.max_upload_parts):
        return f"declared parts {_clip(str(parts))}"
    transfer = message.transfer_uuid
    if not isinstance(transfer, str) or len(transfer) > 64:
        return "bad transfer id"
    if transfer in guard.server.gui._current_file_upload_states:
        return "transfer id in use"
    if len(client.uploads) >= limits.uploads_per_client:
        return "too many uploads in flight for this client"
    if guard.uploads_in_flight() >= limits.uploads_in_total:
        return "too many uploads in flight"
    if parts > 0:
        client.uploads[transfer] = _Upload(message.source_component_uuid, size, parts)
    return ""


def _check_upload_part(guard: Guard, client: ClientState, message: Any) -> str:
    upload = client.uploads.get(message.transfer_uuid)
    if upload is None:
        return "not an upload of this client"
    content = message.content
    index = message.part_index
    if (
        not isinstance(content, bytes)
        or not isinstance(index, int)
        or not 0 <= index < upload.part_count
        or message.source_component_uuid != upload.source
        or upload.received + len(content) > upload.declared
    ):
        _drop_uploads(guard, client, message.transfer_uuid)
        return "part beyond the declared transfer (transfer dropped)"
    upload.received += len(content)
    upload.parts += 1
    if upload.parts >= upload.part_count:
        client.uploads.pop(message.transfer_uuid, None)  # viser completes it now
    return ""


def _check_pointer(guard: Guard, client: ClientState, message: Any) -> str:
    if message.event_type not in ("click", "rect-select"):
        return "unknown pointer event"
    why = _fields_finite(message)
    if why:
        return why
    return "" if client.clicks.take() else "rate"


def _check_gizmo(guard: Guard, client: ClientState, message: Any) -> str:
    why = _fields_finite(message)
    if why:
        return why
    return "" if client.drags.take() else "rate"


def _check_gizmo_phase(guard: Guard, client: ClientState, message: Any) -> str:
    return _fields_finite(message)


#: The message types the page sends that the dashboard needs, and their checks. Every other
#: type (share-URL requests that would open a public tunnel, form and command messages,
#: render responses, ...) is dropped.
_CHECKS = {
    "ViewerCameraMessage": _check_camera,
    "GuiUpdateMessage": _check_gui_update,
    "FileTransferStartUpload": _check_upload_start,
    "FileTransferPart": _check_upload_part,
    "ScenePointerMessage": _check_pointer,
    "TransformControlsUpdateMessage": _check_gizmo,
    "TransformControlsDragStartMessage": _check_gizmo_phase,
    "TransformControlsDragEndMessage": _check_gizmo_phase,
}


# ----------------------------------------------------------------------------- outgoing


def queued_download_bytes(client: Any) -> int:
    """Bytes waiting in this process to be sent to ``client`` (a ``viser.ClientHandle``):
    file parts still in its message buffer, and what its connection could not yet hand to
    the kernel (a window of messages is written whole, then waits for the client to read)."""
    from viser import _messages as m

    buffer = client._websock_connection._state.message_buffer
    with buffer.buffer_lock:
        pending = list(buffer.message_from_id.values())
    queued = sum(len(p.content) for p in pending if isinstance(p, m.FileTransferPart))
    live = client._viser_server._websock_server._live_connections.get(client.client_id)
    transport = getattr(live, "transport", None)
    if transport is not None:
        queued += transport.get_write_buffer_size()
    return queued


def send_download(target: Any, filename: str, content: bytes, limits: Limits | None = None):
    """``target.send_file_download`` unless a client's queue of unsent downloads would exceed
    :attr:`Limits.max_queued_download_bytes` (a page that never reads).

    Raises:
        RefusedError: the client has too much waiting.
    """
    limits = limits or Limits()
    if not (hasattr(target, "_websock_connection") and hasattr(target, "client_id")):
        target.send_file_download(filename, content, save_immediately=True)  # every page
        return
    with _DOWNLOAD_LOCK:  # callbacks run in a pool: check and queue as one step
        queued = queued_download_bytes(target)
        if queued + len(content) > limits.max_queued_download_bytes:
            raise RefusedError(
                f"download refused: {queued} bytes of earlier downloads are still waiting "
                "to be sent to this page"
            )
        target.send_file_download(filename, content, save_immediately=True)


_DOWNLOAD_LOCK = threading.Lock()


# ----------------------------------------------------------------------------- text

_MARKDOWN_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+\-.!|~])")


def escape_markdown(text: str, limit: int = 300) -> str:
    """``text`` (a user string: file name, preset name, message) shown literally by a
    markdown widget: HTML characters become entities, markdown characters are escaped, line
    breaks become spaces, addresses are kept from becoming links, and it is cut to ``limit``
    characters first."""
    text = re.sub(r"[\x00-\x1f\x7f]+", " ", _clip(str(text), limit))
    # The page's renderer (GFM) turns e-mail addresses, "www." and "scheme://" into links
    # even when escaped: an invisible word joiner after '@', in "://" and in "www." keeps
    # them text.
    text = re.sub(r"(@|:(?=//)|(?i:www)(?=\.))", "\\1\u2060", text)
    text = _MARKDOWN_SPECIAL.sub(r"\\\1", text)  # before the entities: they hold '#'
    for char, entity in (("&", "&amp;"), ("<", "&lt;"), (">", "&gt;"), ('"', "&quot;")):
        text = text.replace(char, entity)
    return text


def _clip(text: str, limit: int = 120) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


# ----------------------------------------------------------------------------- real time


class RealTimeGuard:
    """Keeps the control loop from starving the server, and says when it cannot keep up.

    The QP solvers hold Python's interpreter lock while they solve, so a loop that runs periods
    back to back (it is late, it does not catch up) leaves the page, the callbacks and the
    frame loop almost no time: the page stops loading and Pause takes seconds. After each
    period the loop therefore rests at least :attr:`share` of the time the period's work took
    (at least :attr:`least` s); a loop that cannot keep up runs slower than asked, and the page
    says so. When one period's work exceeds :attr:`max_work` s for :attr:`patience` periods in
    a row (a horizon of 100 with compare mode on a loaded machine), the loop pauses with a
    message, because the page can then answer only between periods.

    Attributes:
        share: rest after a period as a share of its work.
        least: shortest rest (s).
        max_work: work per period (s) beyond which the loop counts a period as too slow.
        patience: too-slow periods in a row before the loop pauses.
        lag: real-time factor below ``lag`` times the asked speed is reported.
    """

    def __init__(
        self,
        share: float = 0.5,
        least: float = 0.002,
        max_work: float = 1.0,
        patience: int = 3,
        lag: float = 0.8,
    ) -> None:
        self.share, self.least = share, least
        self.max_work, self.patience, self.lag = max_work, patience, lag
        self.slow_periods = 0
        self.last_work = 0.0

    def after_period(self, work: float) -> tuple[float, bool]:
        """(rest before the next period in s, whether to pause) after ``work`` s of work."""
        self.last_work = work
        self.slow_periods = self.slow_periods + 1 if work > self.max_work else 0
        return max(self.least, self.share * work), self.slow_periods >= self.patience

    def reset(self) -> None:
        self.slow_periods = 0

    def pause_message(self) -> str:
        return (
            f"Paused: one control period took {self.last_work:.1f} s of computation here "
            f"({self.patience} periods in a row over {self.max_work:.1f} s), so the page "
            "could hardly answer. Lower the horizon, raise the period or turn compare off, "
            "then Play."
        )

    def lag_message(self, rtf: float, asked: float, samples: int) -> str:
        """What to show when the loop runs slower than asked ("" when it keeps up)."""
        if samples < 10 or rtf >= self.lag * asked:
            return ""
        return (
            f"This machine cannot keep up: the simulation runs at x{rtf:.2g} instead of "
            f"x{asked:.2g} (periods are not caught up)."
        )
