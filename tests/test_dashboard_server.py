"""The dashboard's web server on a real socket (no ROS): static files from the package only,
Host and WebSocket-Origin checks, read-only, and a client that never reads is dropped while the
others keep their update rate."""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
import time

import numpy as np
import pytest

aiohttp = pytest.importorskip("aiohttp")

from gear_monitor.dashboard.fleet import Fleet  # noqa: E402
from gear_monitor.dashboard.reduction import DashboardConfig  # noqa: E402
from gear_monitor.dashboard.server import QUEUE_SIZE, DashboardServer, load_static  # noqa: E402
from gear_vibration_sim.numerics.sample_block import SampleBlock  # noqa: E402


@pytest.fixture()
def server():
    fleet = Fleet(DashboardConfig())
    fleet.add("/gb", "gb")
    index = np.arange(20_000)
    time_s = index / 20_000.0
    angle = np.mod(2 * np.pi * 40.0 * time_s, 2 * np.pi)
    fleet.on_block("/gb", SampleBlock(("sample_index", "time_s", "pinion_angle_rad",
                                       "pinion_y_acc_m_s2"),
                                      np.column_stack([index, time_s, angle, np.sin(25 * angle)]),
                                      0, "gb"))
    lines = []
    dashboard = DashboardServer(fleet, port=0, update_rate_hz=20.0, log=lines.append)
    dashboard.start()
    dashboard.lines = lines
    yield dashboard
    dashboard.stop()


def raw_request(port: int, request: bytes) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as connection:
        connection.sendall(request)
        chunks = []
        while True:
            chunk = connection.recv(65536)
            if not chunk:
                return b"".join(chunks)
            chunks.append(chunk)


def get(port: int, path: str, host: str | None = None, method: str = "GET") -> tuple[int, bytes]:
    host = host or f"127.0.0.1:{port}"
    reply = raw_request(port, f"{method} {path} HTTP/1.1\r\nHost: {host}\r\n"
                              "Connection: close\r\n\r\n".encode())
    head, _, body = reply.partition(b"\r\n\r\n")
    return int(head.split()[1]), body


def test_binds_loopback_by_default_and_serves_the_page_and_vendored_uplot(server):
    assert server.host == "127.0.0.1" and server.url == f"http://127.0.0.1:{server.port}/"
    status, body = get(server.port, "/")
    assert status == 200 and b"uPlot.iife.min.js" in body
    status, body = get(server.port, "/static/vendor/uplot/uPlot.iife.min.js")
    assert status == 200 and len(body) > 40_000
    status, body = get(server.port, "/static/vendor/uplot/LICENSE")
    assert status == 200 and b"MIT" in body
    assert set(load_static()) >= {"index.html", "app.js", "style.css",
                                  "vendor/uplot/uPlot.min.css"}


@pytest.mark.parametrize("path", [
    "/static/../server.py", "/static/..%2fserver.py", "/static/%2e%2e/%2e%2e/setup.py",
    "/static/vendor/../../fleet.py", "/static//etc/passwd", "/static/%2fetc%2fpasswd",
    "/static/..\\server.py", "/../../../../etc/passwd", "/static/vendor/uplot/../../app.js/."])
def test_no_path_traversal(server, path):
    status, body = get(server.port, path)
    assert status in (400, 404)
    assert b"import" not in body and b"root:" not in body


def test_other_hosts_and_methods_are_refused(server):
    assert get(server.port, "/", host=f"evil.example:{server.port}")[0] == 421
    assert get(server.port, "/", method="POST")[0] == 405
    assert get(server.port, "/api/stats", method="DELETE")[0] == 405


def handshake(port: int, origin: str | None) -> tuple[socket.socket, bytes]:
    """A WebSocket upgrade by hand; returns the socket and the response head."""
    connection = socket.create_connection(("127.0.0.1", port), timeout=5)
    key = base64.b64encode(os.urandom(16)).decode()
    lines = ["GET /ws HTTP/1.1", f"Host: 127.0.0.1:{port}", "Upgrade: websocket",
             "Connection: Upgrade", f"Sec-WebSocket-Key: {key}", "Sec-WebSocket-Version: 13"]
    if origin is not None:
        lines.append(f"Origin: {origin}")
    connection.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += connection.recv(1)
    return connection, head


def text_frame(text: str) -> bytes:
    """A masked client text frame (payload < 126 bytes)."""
    payload = text.encode()
    mask = os.urandom(4)
    return bytes([0x81, 0x80 | len(payload)]) + mask + bytes(
        b ^ mask[i % 4] for i, b in enumerate(payload))


@pytest.mark.parametrize("origin", [None, "http://evil.example", "http://localhost:1",
                                    "null"])
def test_websocket_refused_from_another_origin(server, origin):
    connection, head = handshake(server.port, origin)
    connection.close()
    assert head.startswith(b"HTTP/1.1 403")
    assert server.stats()["refused"] >= 1


def test_a_client_that_never_reads_is_dropped_and_the_others_keep_their_rate(server):
    slow, head = handshake(server.port, f"http://127.0.0.1:{server.port}")
    assert head.startswith(b"HTTP/1.1 101")
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    slow.sendall(text_frame(json.dumps({"view": "gb"})))        # ~100 kB per update, never read

    async def good_client() -> list[tuple[float, str]]:
        received = []
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(f"http://127.0.0.1:{server.port}/ws",
                                          origin=f"http://127.0.0.1:{server.port}") as ws:
                await ws.send_str(json.dumps({"view": "gb"}))
                deadline = time.monotonic() + 60.0
                while time.monotonic() < deadline:
                    message = await ws.receive(timeout=10.0)
                    received.append((time.monotonic(), json.loads(message.data)["type"]))
                    if server.stats()["dropped"] >= 1 and len(received) > 60:
                        break
        return received

    received = asyncio.run(good_client())
    slow.close()
    stats = server.stats()
    assert stats["dropped"] == 1, stats
    assert any("updates behind" in line or "dropped" in line for line in server.lines)
    # The good client's updates kept coming: at least 5 fleet updates per second of its session.
    fleet_times = [t for t, kind in received if kind == "fleet"]
    span = fleet_times[-1] - fleet_times[0]
    assert len(fleet_times) - 1 >= 5 * span
    assert QUEUE_SIZE >= 2
