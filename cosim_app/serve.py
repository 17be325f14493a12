"""``cosim serve SLAVE.yaml``: one contact slave of this project served as a DCP 1.0 slave (cosim.dcp.server).

SLAVE.yaml (the keys as a scenario writes them; errors name the key path)::

    wheel:                    # a rover wheel's geometry keys, plus the mass the wheel carries
      radius_m: 0.125
      width_m: 0.125
      mass_kg: 2.0
      grouser_count: 12
      grouser_height_m: 0.010
      supported_mass_kg: 25.0 # its share of the rover's mass (default 0: the tiers that need one take mass_kg)
    gravity: moon             # or gravity_m_per_s2 (default earth)
    soil: {preset: paper_table1}   # as a scenario's terrain soil
    contact: {type: bekker}        # as a scenario wheel's contact: any non-deforming tier, or an FMU
    dcp: {name: front, host: 127.0.0.1, port: 0, op_mode: NRT, uuid: ...}   # optional; the command line wins

The served wheel's dcpSlaveDescription.xml (the canonical variables of cosim.dcp.description, with the port
actually bound) is written beside SLAVE.yaml as ``<stem>.dcpSlaveDescription.xml`` unless told otherwise. Its
uuid is stable for a file and name (derived from both) unless ``dcp.uuid`` gives one, so a master keeps its
copy of the description across restarts of the server.
"""
from __future__ import annotations

import dataclasses
import logging
import signal
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.contract import CONTACT_PLANE, TERRAIN_WINDOW, ContactPlane, StepInput, WheelSpec, WheelState
from cosim.dcp.description import canonical_description, write_slave_description
from cosim.dcp.server import DcpSlaveServer
from cosim.errors import ConfigError
from cosim.terrain import SoilParameters

from .config import (NON_NEGATIVE, ContactSpec, _read_contact, _read_geometry, _read_gravity, _Section, load_yaml,
                     read_soil, wheel_geometry_defaults)
from .registry import make_slave

OP_MODES = ("NRT", "SRT")


@dataclass(frozen=True)
class ServeSpec:
    """A checked SLAVE.yaml."""

    wheel: WheelSpec
    soil: SoilParameters
    contact: ContactSpec
    name: str
    host: str
    port: int
    op_mode: str
    uuid: str


def is_serve_data(data) -> bool:
    """A SLAVE.yaml's data: a wheel and its contact, no rover."""
    return isinstance(data, dict) and "contact" in data and "wheel" in data and "rover" not in data


def load_serve(path) -> ServeSpec:
    path = Path(path)
    return parse_serve(load_yaml(path, "slave"), path)


def parse_serve(data, path: Path) -> ServeSpec:
    top = _Section(data, "")
    geometry = _Section(top.raw("wheel"), "wheel")
    values = _read_geometry(geometry, wheel_geometry_defaults())
    supported_mass_kg = geometry.number("supported_mass_kg", NON_NEGATIVE, 0.0)
    geometry.done()
    gravity = _read_gravity(top)
    soil = read_soil(top.section("soil"))
    contact = _read_contact(top.section("contact", required=True), path.parent)
    _refuse_deforming(contact)
    dcp = top.section("dcp")
    name = dcp.string("name", path.stem)
    host, port = dcp.string("host", "127.0.0.1"), dcp.integer("port", {"min": 0, "max": 65535}, 0)
    op_mode = dcp.string("op_mode", "NRT", choices=OP_MODES)
    default_uuid = uuid.uuid5(uuid.NAMESPACE_URL, f"rover-cosim:{path.resolve()}:{name}")
    given_uuid = dcp.string("uuid", str(default_uuid))
    dcp.done()
    top.done()
    try:
        slave_uuid = str(uuid.UUID(given_uuid))
    except ValueError:
        raise ConfigError("dcp.uuid", f"not a UUID: {given_uuid!r}") from None
    wheel = WheelSpec(name, values["radius_m"], values["width_m"], values["mass_kg"], values["grouser_count"],
                      values["grouser_height_m"], supported_mass_kg, gravity)
    return ServeSpec(wheel, soil, contact, name, host, port, op_mode, slave_uuid)


def _refuse_deforming(contact: ContactSpec) -> None:
    info = contact.slave_class.info
    if info.terrain == TERRAIN_WINDOW or info.deforms_terrain:
        raise ConfigError("contact.type", f"{contact.type!r} deforms the terrain: it cannot be served over DCP "
                                          f"(it needs the shared terrain, which stays with the master); serve a "
                                          f"single-point tier (bekker, penalty, rigid) or an FMU")


def build_server(spec: ServeSpec, allow=None) -> DcpSlaveServer:
    """The server of a checked spec, bound (port 0: a free one)."""
    first = make_slave(spec.contact)  # an FMU declares its interface on loading: its info comes from it
    description = canonical_description(spec.name, spec.uuid, spec.host, spec.port, first.info.diagnostics,
                                        first.info.terrain == CONTACT_PLANE, spec.wheel.radius_m, spec.wheel.width_m,
                                        op_modes=(spec.op_mode,))
    slaves = iter([first])
    return DcpSlaveServer(lambda: next(slaves, None) or make_slave(spec.contact), spec.wheel, spec.soil,
                          description, spec.host, spec.port, spec.op_mode, allow)


def warm_up(spec: ServeSpec) -> None:
    """One step of a throwaway slave, 1 % of its radius into a level plane, before serving: the first step
    loads or compiles a tier's kernels (0.7 to 3 s for Bekker), longer than a master's per-call timeout."""
    slave = make_slave(spec.contact)
    try:
        slave.setup(spec.wheel, spec.soil)
        slave.start(0.0)
        state = WheelState(spec.name, 0.0, np.array([0.0, 0.0, 0.99 * spec.wheel.radius_m]), np.eye(3), np.zeros(3),
                           np.array([0.0, 1.0, 0.0]))
        plane = ContactPlane(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0]))
        slave.do_step(StepInput(0.0, 1e-3, state, plane if slave.info.terrain == CONTACT_PLANE else None))
        slave.end()
    except Exception as exc:
        raise ConfigError("contact", f"{spec.contact.type!r} failed its warm-up step at rest: "
                                     f"{type(exc).__name__}: {(str(exc).splitlines() or [''])[0]}") from None


def default_description_path(slave_yaml) -> Path:
    slave_yaml = Path(slave_yaml)
    return slave_yaml.with_name(f"{slave_yaml.stem}.dcpSlaveDescription.xml")


def write_description(server: DcpSlaveServer, path) -> Path:
    """The served description with the port actually bound."""
    path = Path(path)
    description = dataclasses.replace(server.description, control_host=server.host, control_port=server.port)
    try:
        write_slave_description(description, path)
    except OSError as exc:
        raise ConfigError("--description-out", f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def serve(args) -> int:
    """The ``serve`` command: bind, write the description, serve until SIGINT/SIGTERM (exit 0)."""
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="%(message)s")
    spec = load_serve(args.slave)
    spec = dataclasses.replace(spec, host=args.host or spec.host, op_mode=args.op_mode or spec.op_mode,
                               port=spec.port if args.port is None else args.port)
    server = build_server(spec, args.allow or None)
    try:
        warm_up(spec)
        path = write_description(server, args.description_out or default_description_path(args.slave))
        print(f"serving {spec.contact.type} for wheel radius {spec.wheel.radius_m:g} m, width "
              f"{spec.wheel.width_m:g} m on {server.address} ({spec.op_mode}); description: {path}")
        print(f"a rover wheel uses it with:\n  contact: {{type: dcp, description: {path}, address: {server.address}}}",
              flush=True)
        received = _serve_until_signal(server)
    finally:
        server.close()
    figures = ", ".join(f"{k} {v}" for k, v in server.counters.items() if v)
    print(f"stopped by {received}; {figures or 'nothing received'}", flush=True)
    return 0


def _serve_until_signal(server: DcpSlaveServer) -> str:
    """Serves until SIGINT or SIGTERM; the signal's name."""
    received = []

    def note(signum, frame):
        received.append(signal.Signals(signum).name)
        server.stop.set()

    previous = {s: signal.signal(s, note) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.serve_forever()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    return received[0]
