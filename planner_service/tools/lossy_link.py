"""A lossy link on loopback, without root: a UDP forwarder that drops a share of the datagrams
each way. A zenoh session that connects to ``endpoint`` (``udp/127.0.0.1:<port>``) reaches the
router's UDP listener through it; ``loss`` may change at any time (a loss window). On TCP a drop
would only be a retransmission; zenoh's UDP link carries each message once, so a dropped
datagram is a message lost, as on a bad Wi-Fi link. (``tc netem`` would need root.)
"""

from __future__ import annotations

import random
import selectors
import socket
import threading


class LossyUdpLink:
    def __init__(self, upstream_port: int, loss: float = 0.0, seed: int = 0):
        self.upstream = ("127.0.0.1", upstream_port)
        self.loss = loss
        self.dropped = self.passed = 0
        self._rng = random.Random(seed)
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._listener.bind(("127.0.0.1", 0))
        self.port = self._listener.getsockname()[1]
        self._upstreams: dict[tuple, socket.socket] = {}  # a socket to the router per client
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ, None)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-link", daemon=True)
        self._thread.start()

    @property
    def endpoint(self) -> str:
        return f"udp/127.0.0.1:{self.port}"

    def _keep(self) -> bool:
        if self._rng.random() < self.loss:
            self.dropped += 1
            return False
        self.passed += 1
        return True

    def _run(self) -> None:
        while not self._stop.is_set():
            for key, _ in self._selector.select(0.2):
                try:
                    if key.data is None:  # from a client, to the router
                        data, client = self._listener.recvfrom(65536)
                        upstream = self._upstreams.get(client) or self._connect(client)
                        if self._keep():
                            upstream.send(data)
                    else:  # from the router, to that client
                        data = key.fileobj.recv(65536)
                        if self._keep():
                            self._listener.sendto(data, key.data)
                except OSError:  # the router restarting: the datagram is lost, as on a real link
                    continue

    def _connect(self, client: tuple) -> socket.socket:
        upstream = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        upstream.connect(self.upstream)
        self._upstreams[client] = upstream
        self._selector.register(upstream, selectors.EVENT_READ, client)
        return upstream

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        for s in (self._listener, *self._upstreams.values()):
            s.close()
        self._selector.close()

    def __enter__(self) -> LossyUdpLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
