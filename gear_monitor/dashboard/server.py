"""The dashboard's web server: the page, its static files and one WebSocket, in its own thread.

aiohttp runs an asyncio loop in a thread beside the rclpy executor of the same process. It reads
the :class:`~.fleet.Fleet` (which the node's callbacks fill) and pushes JSON to every page:

* ``fleet`` (all tiles) ``update_rate_hz`` times a second, and at once after an alarm;
* ``alarm``, each alarm message as soon as it is received;
* ``detail``, the reduced view of the gearbox the page selected (``{"view": name}``, the only
  message a page may send), at the same rate; its z-score history holds only the windows added
  since the previous push (the first push after a selection holds them all).

Read-only: there is no endpoint that changes anything. Hardening: requests must name this server
in ``Host`` (a DNS-rebinding page cannot reach it) and a WebSocket's ``Origin`` must be the page's
own; static files are read once at start from the package's ``static`` folder and served by
exact name from that table (no path is ever resolved from a request); each client has a bounded
queue and a client that falls that many updates behind, or takes longer than
:data:`SEND_TIMEOUT_S` to take one, is disconnected, so a slow or stuck browser never holds up
the others or the node.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import json
import logging
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from aiohttp import WSMsgType, web

from gear_vibration_sim.errors import ParameterError

from . import DEFAULT_HOST, DEFAULT_PORT
from .fleet import Fleet

STATIC_DIR = Path(__file__).resolve().with_name("static")
#: Updates a client may have waiting before it is dropped.
QUEUE_SIZE = 8
#: Longest a single send may take before the client is dropped, s.
SEND_TIMEOUT_S = 5.0
MAX_CLIENTS = 32
#: Largest message a page may send (a view selection), bytes.
MAX_INCOMING_BYTES = 1024

_CONTENT_TYPES = {".html": "text/html", ".js": "text/javascript", ".css": "text/css",
                  ".png": "image/png", ".svg": "image/svg+xml", "": "text/plain"}
_LOOPBACK_NAMES = {"localhost", "127.0.0.1", "::1"}
_SECURITY_HEADERS = {
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; style-src 'self'; "
                               "script-src 'self'; connect-src 'self'; frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
    "Cache-Control": "no-cache",
}


def load_static(directory: Path = STATIC_DIR) -> dict[str, tuple[bytes, str]]:
    """Every file under ``directory`` by its relative URL path, with its content type."""
    table = {}
    for path in sorted(directory.rglob("*")):
        if path.is_file() and not path.name.startswith("."):
            relative = path.relative_to(directory).as_posix()
            table[relative] = (path.read_bytes(),
                               _CONTENT_TYPES.get(path.suffix, "application/octet-stream"))
    return table


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address) is this machine only."""
    if host in _LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass(eq=False)
class _Client:
    ws: web.WebSocketResponse
    transport: Any
    queue: asyncio.Queue
    view: str | None = None
    needs_full: bool = False
    sent: int = 0
    task: asyncio.Task | None = field(default=None, repr=False)


class DashboardServer:
    """Serve the dashboard of ``fleet`` on ``http://host:port/``.

    Parameters
    ----------
    fleet : Fleet
    host : str
        Address to bind; ``127.0.0.1`` by default (a non-loopback one is the caller's choice,
        :func:`~gear_monitor.nodes.dashboard_node` warns about it).
    port : int
        TCP port; 0 picks a free one (see :attr:`port` after :meth:`start`).
    update_rate_hz : float
        Pushes per second, in [1, 60].
    log : callable
        Receives one line per client connected, dropped or refused.
    """

    def __init__(self, fleet: Fleet, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 update_rate_hz: float = 10.0, log: Callable[[str], None] = print,
                 queue_size: int = QUEUE_SIZE, static_dir: Path = STATIC_DIR):
        if not 1.0 <= update_rate_hz <= 60.0:
            raise ParameterError("update_rate_hz", update_rate_hz, "[1, 60] Hz")
        if not 0 <= port <= 65535:
            raise ParameterError("port", port, "[0, 65535]")
        self.fleet = fleet
        self.host = host
        self.port = port
        self.update_rate_hz = update_rate_hz
        self._log = log
        self._queue_size = queue_size
        self._static = load_static(static_dir)
        self._clients: set[_Client] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._runner: web.AppRunner | None = None
        self._broadcaster: asyncio.Task | None = None
        self._last_seq: dict[str, int] = {}
        self.clients_connected = 0
        self.clients_dropped = 0
        self.clients_refused = 0
        self.ticks = 0
        self.fleet.alarm_listeners.append(self._alarm_from_node)

    # -- lifecycle (called from the node's thread) --------------------------------------------
    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self, timeout_s: float = 10.0) -> None:
        """Bind and serve in a thread; returns once listening.

        Raises
        ------
        OSError
            If the address cannot be bound (port in use, unknown host).
        """
        started = threading.Event()
        failure: list[BaseException] = []
        self._loop = asyncio.new_event_loop()

        def serve() -> None:
            asyncio.set_event_loop(self._loop)
            try:
                self._loop.run_until_complete(self._start_site())
            except BaseException as error:     # reported to start()'s caller
                failure.append(error)
                started.set()
                return
            started.set()
            self._loop.run_forever()
            self._loop.run_until_complete(self._shutdown())
            self._loop.close()

        self._thread = threading.Thread(target=serve, name="dashboard-web", daemon=True)
        self._thread.start()
        if not started.wait(timeout_s):
            raise OSError(f"dashboard web server did not start within {timeout_s} s")
        if failure:
            self._thread.join()
            raise failure[0]

    def stop(self) -> None:
        """Close every connection and the listening socket; wait for the thread."""
        if self._loop is not None and self._thread is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(10.0)

    def stats(self) -> dict:
        return {"clients": len(self._clients), "connected": self.clients_connected,
                "dropped": self.clients_dropped, "refused": self.clients_refused,
                "ticks": self.ticks, "update_rate_hz": self.update_rate_hz,
                "gearboxes": len(self.fleet.names())}

    # -- the app ------------------------------------------------------------------------------
    async def _start_site(self) -> None:
        app = web.Application(middlewares=[self._guard], client_max_size=MAX_INCOMING_BYTES)
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._websocket)
        app.router.add_get("/api/stats", self._stats)
        app.router.add_get("/static/{name:.+}", self._file)
        app.router.add_get("/favicon.ico", self._no_content)
        # aiohttp's access log would write a line per request to the node's stderr.
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False,
                                    shutdown_timeout=1.0)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        await site.start()
        sockets = site._server.sockets if site._server else ()
        if sockets:
            self.port = sockets[0].getsockname()[1]
        self._broadcaster = asyncio.get_running_loop().create_task(self._broadcast_forever())

    async def _shutdown(self) -> None:
        if self._broadcaster is not None:
            self._broadcaster.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._broadcaster
        for client in list(self._clients):
            self._disconnect(client)
        if self._runner is not None:
            await self._runner.cleanup()

    def _host_allowed(self, host_header: str | None) -> bool:
        """``Host`` names this server: a loopback name when bound to loopback, the bound address
        otherwise (any name when bound to all interfaces)."""
        if not host_header:
            return False
        name = host_header.rsplit(":", 1)[0] if not host_header.endswith("]") else host_header
        name = name.strip("[]")
        if self.host in ("0.0.0.0", "::", ""):
            return True
        if is_loopback(self.host):
            return is_loopback(name)
        return name == self.host

    @web.middleware
    async def _guard(self, request: web.Request, handler: Callable) -> web.StreamResponse:
        if not self._host_allowed(request.headers.get("Host")):
            return web.Response(status=421, text="misdirected request: unknown Host\n")
        if request.method != "GET":
            return web.Response(status=405, text="read-only\n")
        response = await handler(request)
        if not response.prepared:
            response.headers.update(_SECURITY_HEADERS)
        return response

    async def _index(self, request: web.Request) -> web.Response:
        return self._static_response("index.html")

    async def _file(self, request: web.Request) -> web.Response:
        return self._static_response(request.match_info["name"])

    def _static_response(self, name: str) -> web.Response:
        entry = self._static.get(name)          # exact names only: nothing is resolved
        if entry is None:
            return web.Response(status=404, text="not found\n")
        body, content_type = entry
        return web.Response(body=body, content_type=content_type,
                            charset="utf-8" if content_type.startswith("text") else None)

    async def _no_content(self, request: web.Request) -> web.Response:
        return web.Response(status=204)

    async def _stats(self, request: web.Request) -> web.Response:
        return web.json_response(self.stats())

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        origin = request.headers.get("Origin")
        if origin != f"http://{request.headers.get('Host')}":
            self.clients_refused += 1
            self._log(f"refused a WebSocket from origin {origin!r}")
            return web.Response(status=403, text="forbidden origin\n")
        if len(self._clients) >= MAX_CLIENTS:
            self.clients_refused += 1
            return web.Response(status=503, text="too many clients\n")
        # No permessage-deflate: zlib shrinks the base64 chart arrays little, for about as much
        # CPU as their reduction, in a worker thread aiohttp hands large frames to.
        ws = web.WebSocketResponse(max_msg_size=MAX_INCOMING_BYTES, heartbeat=None,
                                   compress=False)
        await ws.prepare(request)
        client = _Client(ws, request.transport, asyncio.Queue(self._queue_size))
        self._clients.add(client)
        self.clients_connected += 1
        client.task = asyncio.get_running_loop().create_task(self._send_forever(client))
        self._offer(client, self._fleet_text())
        try:
            async for message in ws:
                if message.type == WSMsgType.TEXT:
                    self._on_client_message(client, message.data)
                elif message.type == WSMsgType.ERROR:
                    break
        finally:
            self._disconnect(client)
        return ws

    def _on_client_message(self, client: _Client, text: str) -> None:
        try:
            request = json.loads(text)
        except ValueError:
            return
        if isinstance(request, dict) and "view" in request:
            view = request["view"]
            if view is None or (isinstance(view, str) and view in self.fleet.names()):
                client.view = view
                client.needs_full = view is not None

    # -- pushing ------------------------------------------------------------------------------
    def _offer(self, client: _Client, text: str) -> None:
        """Queue ``text`` for ``client``, or drop the client whose queue is full."""
        try:
            client.queue.put_nowait(text)
        except asyncio.QueueFull:
            self._log(f"dropped a client {self._queue_size} updates behind")
            self.clients_dropped += 1
            self._disconnect(client)

    def _disconnect(self, client: _Client) -> None:
        if client not in self._clients:
            return
        self._clients.discard(client)
        if client.task is not None:
            client.task.cancel()
        if client.transport is not None:
            # abort(): a close handshake would wait for a client that may not read at all.
            client.transport.abort()

    async def _send_forever(self, client: _Client) -> None:
        try:
            while True:
                text = await client.queue.get()
                await asyncio.wait_for(client.ws.send_str(text), SEND_TIMEOUT_S)
                client.sent += 1
        except asyncio.CancelledError:
            raise
        except (asyncio.TimeoutError, ConnectionError, RuntimeError) as error:
            if client in self._clients:
                self._log(f"dropped a client: {type(error).__name__}")
                self.clients_dropped += 1
                self._disconnect(client)

    def _fleet_text(self) -> str:
        return json.dumps({**self.fleet.fleet(), "server_wall_s": time.time()})

    async def _broadcast_forever(self) -> None:
        period = 1.0 / self.update_rate_hz
        loop = asyncio.get_running_loop()
        next_tick = loop.time()
        while True:
            next_tick += period
            try:
                self._broadcast()
            except Exception:                     # a bug here must not end the pushes
                logging.getLogger(__name__).exception("dashboard update failed")
            self.ticks += 1
            # Late ticks are skipped, not bunched: a display needs the latest state only.
            next_tick = max(next_tick, loop.time())
            await asyncio.sleep(next_tick - loop.time())

    def _broadcast(self) -> None:
        self.fleet.set_viewed({c.view for c in self._clients if c.view is not None})
        if not self._clients:
            return
        fleet = self._fleet_text()
        # One delta per viewed gearbox, shared by its viewers; a new viewer gets everything.
        deltas: dict[str, str | None] = {}
        for client in list(self._clients):
            self._offer(client, fleet)
            if client.view is None or client not in self._clients:
                continue
            if client.needs_full:
                client.needs_full = False
                text, _ = self._detail_text(client.view, 0)
            else:
                if client.view not in deltas:
                    deltas[client.view], seq = self._detail_text(
                        client.view, self._last_seq.get(client.view, 0))
                    self._last_seq[client.view] = seq
                text = deltas[client.view]
            if text is not None:
                self._offer(client, text)

    def _detail_text(self, name: str, after_seq: int) -> tuple[str | None, int]:
        """The detail message of ``name`` with the windows after ``after_seq``, and the last
        window's sequence number."""
        detail = self.fleet.detail(name, after_seq)
        if detail is None:
            return None, after_seq
        return json.dumps({**detail, "server_wall_s": time.time()}), detail["seq"]

    def _alarm_from_node(self, entry: dict) -> None:
        """Called in the node's thread: push the alarm and the changed tiles at once."""
        loop = self._loop
        if loop is not None and loop.is_running():
            loop.call_soon_threadsafe(self._push_alarm, entry)

    def _push_alarm(self, entry: dict) -> None:
        text = json.dumps({"type": "alarm", **entry, "server_wall_s": time.time()})
        fleet = self._fleet_text()
        for client in list(self._clients):
            self._offer(client, text)
            if client in self._clients:
                self._offer(client, fleet)
