"""Load generators for the service's throughput figures (``make bench``'s ``service`` section).

Two clients submit the same small job over keep-alive connections, each connection one
request at a time:

- ``keepalive_round``: one asyncio stream per client, the request written as bytes and the
  response read by its Content-Length, the way a server benchmark's load generator (wrk,
  hey) works.  It spends about 0.1 ms of CPU a request, so on a 2-core machine the figure
  is the server's.
- ``httpx_round``: a thread per client, each with an ``httpx.Client``: what a Python user's
  script does.  httpx spends about 2 ms of CPU a request under the GIL, so on 2 cores this
  client, not the server, sets the figure; it is kept beside the other for that reading.
"""

from __future__ import annotations

import asyncio
import json
import threading
import time

import numpy as np

__all__ = ["httpx_round", "keepalive_round"]


def _summary(clients: int, latencies: list[float], wall: float) -> dict:
    return {"clients": clients, "submissions": len(latencies), "per_second": len(latencies) / wall,
            "p50_ms": 1e3 * float(np.percentile(latencies, 50)),
            "p99_ms": 1e3 * float(np.percentile(latencies, 99))}


async def _keepalive_client(port: int, requests: int, message: bytes, latencies: list[float]) -> None:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    try:
        for _ in range(requests):
            started = time.perf_counter()
            writer.write(message)
            status = await reader.readline()
            length = 0
            while (line := await reader.readline()) not in (b"\r\n", b""):
                if line.lower().startswith(b"content-length:"):
                    length = int(line.split(b":", 1)[1])
            await reader.readexactly(length)
            latencies.append(time.perf_counter() - started)
            if b" 202 " not in status:
                raise RuntimeError(f"POST /jobs answered {status!r}")
    finally:
        writer.close()


def keepalive_round(port: int, clients: int, requests_per_client: int, body: dict) -> dict:
    """``clients`` concurrent connections, each posting ``body`` to /jobs in turn."""
    payload = json.dumps(body).encode()
    message = (f"POST /jobs HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n"
               f"Content-Length: {len(payload)}\r\n\r\n").encode() + payload
    latencies: list[float] = []

    async def everyone() -> None:
        await asyncio.gather(*(_keepalive_client(port, requests_per_client, message, latencies)
                               for _ in range(clients)))

    started = time.perf_counter()
    asyncio.run(everyone())
    return _summary(clients, latencies, time.perf_counter() - started)


def httpx_round(url: str, clients: int, requests_per_client: int, body: dict) -> dict:
    """``clients`` threads, each with its own ``httpx.Client``, posting ``body`` to /jobs in turn."""
    import httpx

    latencies: list[float] = []
    lock = threading.Lock()

    def client_loop() -> None:
        with httpx.Client(base_url=url, timeout=60) as client:
            for _ in range(requests_per_client):
                started = time.perf_counter()
                response = client.post("/jobs", json=body)
                elapsed = time.perf_counter() - started
                if response.status_code != 202:
                    raise RuntimeError(f"POST /jobs answered {response.status_code}")
                with lock:
                    latencies.append(elapsed)

    threads = [threading.Thread(target=client_loop) for _ in range(clients)]
    started = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return _summary(clients, latencies, time.perf_counter() - started)
