"""A lossy UDP relay for tests: sits on 127.0.0.1 between a DCP master (the client) and a DCP slave (the
server) and drops, duplicates or reorders chosen datagrams, counting what it did per direction.

    with LossyRelay(server_address, to_server=Faults(types={PduType.DAT_INPUT_OUTPUT}, drop_at={3})) as relay:
        master_talks_to(relay.address)
        assert relay.dropped["to_server"] == 1

A rule (`Faults`) applies to the datagrams of its direction whose type id (first byte) is in `types` (None = all);
`*_at` are 0-based indices among those matching datagrams, the probabilities (seeded) apply to the others. At
most one action per datagram, checked in the order drop, duplicate, reorder. Reorder = swap with the next
datagram in that direction; one held that long without a successor (`hold_s`) is sent on as it was, uncounted.
CFG_target_network_information sent to the server is rewritten to name the relay, so that the slave's data
PDUs come back through it. The relay hides ICMP errors (a server that is gone just stops answering).
"""
from __future__ import annotations

import random
import selectors
import socket
import threading
import time
from dataclasses import dataclass, field, replace

from cosim.dcp.pdu import PduError, PduType, TargetNetworkInformation, decode, encode

DIRECTIONS = ("to_server", "to_client")


@dataclass(frozen=True)
class Faults:
    types: frozenset[int] | None = None
    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    drop_at: frozenset[int] = field(default_factory=frozenset)
    duplicate_at: frozenset[int] = field(default_factory=frozenset)
    reorder_at: frozenset[int] = field(default_factory=frozenset)

    def __post_init__(self):
        for name in ("types", "drop_at", "duplicate_at", "reorder_at"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, frozenset(value))


class _Lane:
    """One direction: its rule, its random stream, how many datagrams matched it, the one held back for a swap."""

    def __init__(self, faults: Faults, rng: random.Random):
        self.faults, self.rng = faults, rng
        self.matched = 0
        self.held: tuple[bytes, float] | None = None

    def action(self, datagram: bytes) -> str | None:
        f = self.faults
        if not datagram or (f.types is not None and datagram[0] not in f.types):
            return None
        index, self.matched = self.matched, self.matched + 1
        draw = self.rng.random()  # one draw per matching datagram: the stream does not depend on the indices
        for action, at in (("drop", f.drop_at), ("duplicate", f.duplicate_at), ("reorder", f.reorder_at)):
            if index in at:
                return action
        for action, threshold in (("drop", f.drop), ("duplicate", f.drop + f.duplicate),
                                  ("reorder", f.drop + f.duplicate + f.reorder)):
            if draw < threshold:
                return action
        return None


class LossyRelay:
    def __init__(self, server_address: tuple[str, int], *, to_server: Faults = Faults(),
                 to_client: Faults = Faults(), seed: int = 0, hold_s: float = 0.05):
        self.server_address = server_address
        self.hold_s = hold_s
        self.dropped = dict.fromkeys(DIRECTIONS, 0)
        self.duplicated = dict.fromkeys(DIRECTIONS, 0)
        self.reordered = dict.fromkeys(DIRECTIONS, 0)
        self.forwarded = dict.fromkeys(DIRECTIONS, 0)
        rng = random.Random(seed)
        self._lanes = {"to_server": _Lane(to_server, random.Random(rng.random())),
                       "to_client": _Lane(to_client, random.Random(rng.random()))}
        self._front = self._bound_socket()  # faces the client
        self._back = self._bound_socket()  # faces the server
        self._client: tuple[str, int] | None = None
        self._wake_r, self._wake_w = socket.socketpair()
        self._stop = False
        self._thread = threading.Thread(target=self._serve, name="LossyRelay", daemon=True)

    @property
    def address(self) -> tuple[str, int]:
        """Where the client sends to."""
        return self._front.getsockname()

    def __enter__(self) -> LossyRelay:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._stop = True
        self._wake_w.send(b"x")
        self._thread.join(timeout=5.0)
        for sock in (self._front, self._back, self._wake_r, self._wake_w):
            sock.close()

    @staticmethod
    def _bound_socket() -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        return sock

    def _serve(self) -> None:
        selector = selectors.DefaultSelector()
        selector.register(self._front, selectors.EVENT_READ, "to_server")
        selector.register(self._back, selectors.EVENT_READ, "to_client")
        selector.register(self._wake_r, selectors.EVENT_READ, None)
        while not self._stop:
            for key, _ in selector.select(timeout=self._next_flush_s()):
                if key.data is not None:
                    self._receive(key.fileobj, key.data)
            self._flush_stale()
        selector.close()

    def _receive(self, sock: socket.socket, direction: str) -> None:
        try:
            datagram, sender = sock.recvfrom(65536)
        except OSError:  # ICMP port unreachable from a peer that is gone
            return
        if direction == "to_server":
            self._client = sender
            datagram = self._via_relay(datagram)
        self._route(direction, datagram)

    def _via_relay(self, datagram: bytes) -> bytes:
        if not datagram or datagram[0] != PduType.CFG_TARGET_NETWORK_INFORMATION:
            return datagram
        try:
            info = decode(datagram)
        except PduError:
            return datagram
        host, port = self._back.getsockname()
        return encode(replace(info, ip=host, port=port)) if isinstance(info, TargetNetworkInformation) else datagram

    def _route(self, direction: str, datagram: bytes) -> None:
        lane = self._lanes[direction]
        action = lane.action(datagram)
        if action == "drop":
            self.dropped[direction] += 1
            return
        if action == "reorder" and lane.held is None:
            lane.held = (datagram, time.perf_counter())
            return
        self._send(direction, datagram)
        if lane.held is not None:
            self.reordered[direction] += 1
            self._send(direction, lane.held[0])
            lane.held = None
        if action == "duplicate":
            self.duplicated[direction] += 1
            self._send(direction, datagram)

    def _send(self, direction: str, datagram: bytes) -> None:
        if direction == "to_server":
            target, sock = self.server_address, self._back
        else:
            target, sock = self._client, self._front
        if target is None:  # the server spoke before any client did
            return
        try:
            sock.sendto(datagram, target)
            self.forwarded[direction] += 1
        except OSError:
            pass

    def _next_flush_s(self) -> float | None:
        held = [lane.held[1] for lane in self._lanes.values() if lane.held is not None]
        return max(0.0, min(held) + self.hold_s - time.perf_counter()) if held else None

    def _flush_stale(self) -> None:
        now = time.perf_counter()
        for direction, lane in self._lanes.items():
            if lane.held is not None and now - lane.held[1] >= self.hold_s:
                self._send(direction, lane.held[0])
                lane.held = None
