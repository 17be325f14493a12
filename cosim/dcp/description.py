"""The dcpSlaveDescription (DCP 1.0): read from an XML file or a .dcpx archive, written, and the canonical one.

A DCP slave comes with an XML description of what it offers, written by whatever tool built it:
``<dcpSlaveDescription dcpMajorVersion dcpMinorVersion dcpSlaveName uuid ...>`` holding, in this order,
``OpMode`` (``HardRealTime`` / ``SoftRealTime`` / ``NonRealTime``), ``TimeRes`` (``Resolution numerator=1
denominator=1000 fixed=true`` by default, or ``ResolutionRange``), ``TransportProtocols/UDP_IPv4
maxPduSize=65507`` with ``Control host port``, ``CapabilityFlags`` and ``Variables``: each ``Variable name
valueReference [description variability declaredType]`` holds one causality element (``Input``, ``Output``,
``Parameter``, ``StructuralParameter``) holding one data type element (``Int8`` .. ``Uint64``, ``Float32``,
``Float64``, ``String``, ``Binary``, with ``unit``, ``start`` [a list], ...) and optionally ``Dimensions``.
A ``.dcpx`` is a zip archive with ``dcpSlaveDescription.xml`` at its root.

The reader is lenient with what writers leave out (descriptions, units, start values, maxPduSize, TimeRes,
the OpMode entries, the control address: the YAML ``address`` overrides it anyway) and strict with what is
used: the uuid (STC_register sends it), each variable's name and valueReference (integer, unique), its
causality and data type elements, its declared type, start values, the control address and maxPduSize when
given. Every error is a ConfigError at the YAML key, one line naming the file, the variable and the fault.

``canonical_description`` is what ``cosim serve`` offers (the contract as Float64 variables, value references
from 1: inputs, outputs, parameters) and ``canonical_mapping`` the YAML mapping of it (cosim.mapping) a
``type: dcp`` contact uses when it gives none.
"""
from __future__ import annotations

import ipaddress
import re
import uuid as uuid_module
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

from ..errors import ConfigError

ARCHIVE_MEMBER = "dcpSlaveDescription.xml"
UDP_MAX_PDU_BYTES = 65507  # the XSD's default maxPduSize for UDP_IPv4: the largest UDP payload over IPv4
_MAX_DESCRIPTION_BYTES = 16 * 2**20
OP_MODES = {"HardRealTime": "HRT", "SoftRealTime": "SRT", "NonRealTime": "NRT"}  # in the XSD's order
_UNDECLARED_OP_MODES = frozenset({"NRT", "SRT"})  # taken when none is declared; STC_register's NACK tells otherwise
CAUSALITIES = {"Input": "input", "Output": "output", "Parameter": "parameter",
               "StructuralParameter": "structuralParameter"}
DATA_TYPES = ("Uint8", "Uint16", "Uint32", "Uint64", "Int8", "Int16", "Int32", "Int64", "Float32", "Float64",
              "String", "Binary")  # element names; DcpVariable.data_type is the lower-case spelling
_NUMERIC = DATA_TYPES[:10]
_DEFAULT_VARIABILITY = {"input": "continuous", "output": "continuous", "parameter": "fixed",
                        "structuralParameter": "fixed"}
_HOSTNAME = re.compile(r"[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?")
_UNSIGNED = re.compile(r"\+?[0-9]+")


@dataclass(frozen=True)
class DcpVariable:
    """One scalar (or array) variable of a DCP slave; reads like fmpy's ModelVariable for cosim.mapping."""

    name: str
    value_reference: int
    causality: str  # input | output | parameter | structuralParameter
    data_type: str  # float64, uint16, ... (cosim.dcp.pdu.DataType[data_type.upper()])
    unit: str | None = None  # its own or its declared type's
    start: float | None = None  # scalar numeric start value
    description: str = ""
    variability: str = "continuous"
    dimensions: tuple[tuple[str, int], ...] = ()  # ("constant", n) / ("linkedVR", vr) per Dimension

    @property
    def valueReference(self) -> int:  # noqa: N802 (fmpy's spelling)
        return self.value_reference

    @property
    def type(self) -> str:
        return self.data_type.capitalize()

    @property
    def declaredType(self):  # noqa: N802 (fmpy's spelling); the unit is resolved when read
        return None


@dataclass(frozen=True)
class SlaveDescription:
    name: str
    uuid: str  # 36 characters, lower case, no braces
    op_modes: frozenset[str]  # of HRT, SRT, NRT
    control_host: str | None  # None: not given (the YAML address must say it)
    control_port: int | None
    time_resolutions: tuple[tuple[int, int], ...]  # (numerator, denominator) s; empty: not given
    variables: tuple[DcpVariable, ...]
    max_pdu_size: int = UDP_MAX_PDU_BYTES
    description: str = ""
    time_resolution_fixed: bool = False  # True: the only resolution the slave accepts is time_resolutions[0]
    time_resolution_ranges: tuple[tuple[int, int, int], ...] = ()  # (numerator from, to, denominator)
    version: tuple[int, int] = (1, 0)

    def variable(self, name: str) -> DcpVariable | None:
        return next((v for v in self.variables if v.name == name), None)


# -- reading -----------------------------------------------------------------------------------------------
def read_slave_description(path, where: str = "") -> SlaveDescription:
    """The checked description in ``path`` (XML, or a .dcpx archive), or a ConfigError at YAML key ``where``."""
    path = Path(path)
    reader = _Reader(where, path.name)
    root = reader.parse(_description_bytes(path, reader))
    return reader.description(root, path.stem)


def _description_bytes(path: Path, reader) -> bytes:
    if not path.is_file():
        raise ConfigError(reader.where, f"DCP slave description not found: {path}")
    if path.suffix.lower() != ".dcpx" and not zipfile.is_zipfile(path):
        return path.read_bytes()
    try:
        with zipfile.ZipFile(path) as archive:
            member = archive.getinfo(ARCHIVE_MEMBER)
            if member.file_size > _MAX_DESCRIPTION_BYTES:
                raise reader.error(f"{ARCHIVE_MEMBER} is {member.file_size} bytes; more than a description")
            return archive.read(member)
    except KeyError:
        raise reader.error(f"the archive holds no {ARCHIVE_MEMBER} at its root") from None
    except zipfile.BadZipFile as exc:
        raise reader.error(f"not a .dcpx (zip) archive: {exc}") from None


class _Reader:
    """Reads one description; its errors name the YAML key and the file."""

    def __init__(self, where: str, source: str):
        self.where, self.source = where, source

    def error(self, message: str) -> ConfigError:
        return ConfigError(self.where, f"{self.source}: {message}")

    def parse(self, data: bytes):
        # expat would expand internal entities (a "billion laughs" file); a description needs no DTD
        if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
            raise self.error("DOCTYPE and entity declarations are refused in a slave description")
        try:
            root = ElementTree.fromstring(data)
        except ElementTree.ParseError as exc:
            raise self.error(f"not well-formed XML: {exc}") from None
        for element in root.iter():
            element.tag = element.tag.rpartition("}")[2]  # namespaces carry nothing here
        if root.tag != "dcpSlaveDescription":
            raise self.error(f"root element is <{root.tag}>; expected <dcpSlaveDescription>")
        return root

    def description(self, root, default_name: str) -> SlaveDescription:
        units = self.declared_units(root)
        resolutions, fixed, ranges = self.time_resolutions(root.find("TimeRes"))
        host, port, max_pdu = self.udp(root.find("TransportProtocols/UDP_IPv4"))
        variables = tuple(self.variable(v, i, units) for i, v in enumerate(root.findall("Variables/Variable")))
        self.check_unique(variables)
        return SlaveDescription(name=(root.get("dcpSlaveName") or "").strip() or default_name,
                                uuid=self.uuid(root.get("uuid")), op_modes=self.op_modes(root.find("OpMode")),
                                control_host=host, control_port=port, time_resolutions=resolutions,
                                variables=variables, max_pdu_size=max_pdu,
                                description=root.get("description", ""), time_resolution_fixed=fixed,
                                time_resolution_ranges=ranges, version=self.version(root))

    def unsigned(self, text, what: str, bits: int, minimum: int = 0) -> int:
        stripped = (text or "").strip()
        value = int(stripped) if _UNSIGNED.fullmatch(stripped) else -1
        if not minimum <= value < 2**bits:
            kind = "a positive" if minimum else "an unsigned"
            raise self.error(f"{what} {text!r} is not {kind} {bits}-bit integer")
        return value

    def version(self, root) -> tuple[int, int]:
        major = self.unsigned(root.get("dcpMajorVersion", "1"), "dcpMajorVersion", 8)
        minor = self.unsigned(root.get("dcpMinorVersion", "0"), "dcpMinorVersion", 8)
        if major != 1:
            raise self.error(f"dcpMajorVersion {major} is not supported (DCP 1.x)")
        return major, minor

    def uuid(self, text) -> str:
        if text is None:
            raise self.error("<dcpSlaveDescription> has no uuid (STC_register sends it)")
        try:
            return str(uuid_module.UUID(text.strip().strip("{}")))
        except ValueError:
            raise self.error(f"uuid {text!r} is not a UUID (8-4-4-4-12 hex digits)") from None

    @staticmethod
    def op_modes(element) -> frozenset[str]:
        declared = frozenset(mode for tag, mode in OP_MODES.items() if element is not None and
                             element.find(tag) is not None)
        return declared or _UNDECLARED_OP_MODES

    def time_resolutions(self, element):
        if element is None:
            return (), False, ()
        resolutions, fixed = [], False
        for r in element.findall("Resolution"):
            resolutions.append((self.unsigned(r.get("numerator", "1"), "TimeRes: Resolution numerator", 32, 1),
                                self.unsigned(r.get("denominator", "1000"), "TimeRes: Resolution denominator", 32, 1)))
            fixed = fixed or self.boolean(r.get("fixed", "true"), "TimeRes: Resolution fixed")
        ranges = tuple((self.unsigned(r.get("numeratorFrom"), "TimeRes: ResolutionRange numeratorFrom", 32, 1),
                        self.unsigned(r.get("numeratorTo"), "TimeRes: ResolutionRange numeratorTo", 32, 1),
                        self.unsigned(r.get("denominator"), "TimeRes: ResolutionRange denominator", 32, 1))
                       for r in element.findall("ResolutionRange"))
        return tuple(resolutions), fixed and len(resolutions) == 1 and not ranges, ranges

    def boolean(self, text: str, what: str) -> bool:
        value = {"true": True, "1": True, "false": False, "0": False}.get(text.strip())
        if value is None:
            raise self.error(f"{what} {text!r} is not a boolean (true or false)")
        return value

    def udp(self, element):
        """(control host, control port, maxPduSize) of the UDP_IPv4 transport; None where not given."""
        if element is None:
            return None, None, UDP_MAX_PDU_BYTES
        max_pdu = self.unsigned(element.get("maxPduSize", str(UDP_MAX_PDU_BYTES)), "UDP_IPv4 maxPduSize", 32, 1)
        if max_pdu > UDP_MAX_PDU_BYTES:
            raise self.error(f"UDP_IPv4 maxPduSize {max_pdu} exceeds the {UDP_MAX_PDU_BYTES} bytes of a UDP datagram")
        control = element.find("Control")
        if control is None:
            return None, None, max_pdu
        host = (control.get("host") or "").strip() or None
        if host is not None and not _valid_host(host):
            raise self.error(f"Control host {host!r} is neither an IPv4 address nor a host name")
        port = control.get("port")
        return host, None if port is None else self.unsigned(port, "Control port", 16, 1), max_pdu

    def declared_units(self, root) -> dict[str, str | None]:
        """TypeDefinitions: SimpleType name -> the unit of its data type element."""
        units = {}
        for simple in root.findall("TypeDefinitions/SimpleType"):
            types = [c for c in simple if c.tag in DATA_TYPES]
            units[simple.get("name", "")] = types[0].get("unit") if types else None
        return units

    def variable(self, element, index: int, declared_units) -> DcpVariable:
        name = (element.get("name") or "").strip()
        if not name:
            raise self.error(f"Variables/Variable[{index}] has no name")
        label = f"variable {name!r}"
        reference = element.get("valueReference")
        if reference is None:
            raise self.error(f"{label} has no valueReference")
        value_reference = self.unsigned(reference, f"{label}: valueReference", 64)
        causality_element = self.only_child(element, CAUSALITIES, label, "causality element")
        causality = CAUSALITIES[causality_element.tag]
        data_type = self.only_child(causality_element, DATA_TYPES, label, "data type element")
        unit = data_type.get("unit")
        declared = element.get("declaredType")
        if unit is None and declared is not None:
            if declared not in declared_units:
                raise self.error(f"{label}: declaredType {declared!r} is not a TypeDefinitions SimpleType")
            unit = declared_units[declared]
        return DcpVariable(name, value_reference, causality, data_type.tag.lower(), unit,
                           self.start(data_type, label), element.get("description", ""),
                           element.get("variability", _DEFAULT_VARIABILITY[causality]),
                           self.dimensions(causality_element.find("Dimensions"), label))

    def only_child(self, parent, tags, label: str, what: str):
        found = [c for c in parent if c.tag in tags]
        if len(found) == 1:
            return found[0]
        if found:
            raise self.error(f"{label} has {len(found)} {what}s (<{'>, <'.join(c.tag for c in found)}>); "
                             f"expected one")
        others = [c.tag for c in parent if c.tag not in ("Dimensions", "Dependencies", "Annotations")]
        if others:
            raise self.error(f"{label}: <{others[0]}> is not a DCP {what} ({', '.join(tags)})")
        raise self.error(f"{label} has no {what} ({', '.join(tags)})")

    def start(self, data_type, label: str) -> float | None:
        text = data_type.get("start")
        if text is None or data_type.tag not in _NUMERIC:
            return None
        parse = float if data_type.tag.startswith("Float") else int
        try:
            values = [parse(token) for token in text.split()]
        except ValueError:
            raise self.error(f"{label}: start {text!r} is not a list of {data_type.tag} values") from None
        return float(values[0]) if len(values) == 1 else None

    def dimensions(self, element, label: str) -> tuple[tuple[str, int], ...]:
        if element is None:
            return ()
        dimensions = []
        for d in element.findall("Dimension"):
            kinds = [k for k in ("constant", "linkedVR") if d.get(k) is not None]
            if len(kinds) != 1:
                raise self.error(f"{label}: a Dimension needs one of constant or linkedVR")
            dimensions.append((kinds[0], self.unsigned(d.get(kinds[0]), f"{label}: Dimension {kinds[0]}", 64)))
        return tuple(dimensions)

    def check_unique(self, variables):
        names, references = {}, {}
        for v in variables:
            if v.name in names:
                raise self.error(f"variable name {v.name!r} appears twice (valueReferences {names[v.name]} and "
                                 f"{v.value_reference})")
            if v.value_reference in references:
                raise self.error(f"variable {v.name!r}: valueReference {v.value_reference} is already used by "
                                 f"{references[v.value_reference]!r}")
            names[v.name], references[v.value_reference] = v.value_reference, v.name


def _valid_host(host: str) -> bool:
    try:
        ipaddress.IPv4Address(host)
        return True
    except ValueError:
        return bool(_HOSTNAME.fullmatch(host)) and not host.replace(".", "").isdigit()


# -- writing -----------------------------------------------------------------------------------------------
def write_slave_description(description: SlaveDescription, path) -> None:
    """The description as DCP defines it, in ``path`` (XML; a .dcpx archive if the name ends so)."""
    root = _description_element(description)
    ElementTree.indent(root)
    data = ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"
    path = Path(path)
    if path.suffix.lower() == ".dcpx":
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(ARCHIVE_MEMBER, data)
    else:
        path.write_bytes(data)


def _description_element(d: SlaveDescription):
    root = ElementTree.Element("dcpSlaveDescription", dcpMajorVersion=str(d.version[0]),
                               dcpMinorVersion=str(d.version[1]), dcpSlaveName=d.name, uuid=d.uuid)
    if d.description:
        root.set("description", d.description)
    root.set("generationTool", "rover-cosim")
    root.set("variableNamingConvention", "flat")
    op_mode = ElementTree.SubElement(root, "OpMode")
    for tag, mode in OP_MODES.items():
        if mode in d.op_modes:
            ElementTree.SubElement(op_mode, tag)
    time_res = ElementTree.SubElement(root, "TimeRes")
    for numerator, denominator in d.time_resolutions:
        ElementTree.SubElement(time_res, "Resolution", numerator=str(numerator), denominator=str(denominator),
                               fixed="true" if d.time_resolution_fixed else "false")
    for start, end, denominator in d.time_resolution_ranges:
        ElementTree.SubElement(time_res, "ResolutionRange", numeratorFrom=str(start), numeratorTo=str(end),
                               denominator=str(denominator))
    _transport_element(ElementTree.SubElement(root, "TransportProtocols"), d)
    ElementTree.SubElement(root, "CapabilityFlags", canAcceptConfigPdus="true")
    variables = ElementTree.SubElement(root, "Variables")
    for v in d.variables:
        _variable_element(variables, v)
    return root


def _transport_element(parent, d: SlaveDescription):
    udp = ElementTree.SubElement(parent, "UDP_IPv4", maxPduSize=str(d.max_pdu_size))
    if d.control_host is None and d.control_port is None:
        return
    control = ElementTree.SubElement(udp, "Control")
    if d.control_host is not None:
        control.set("host", d.control_host)
    if d.control_port is not None:
        control.set("port", str(d.control_port))
        # data PDUs travel on the control socket: the only port offered for them
        data = ElementTree.SubElement(udp, "DAT_input_output")
        if d.control_host is not None:
            data.set("host", d.control_host)
        ElementTree.SubElement(data, "AvailablePort", port=str(d.control_port))


def _variable_element(parent, v: DcpVariable):
    element = ElementTree.SubElement(parent, "Variable", name=v.name, valueReference=str(v.value_reference))
    if v.description:
        element.set("description", v.description)
    if v.variability != "continuous":  # the XSD's default
        element.set("variability", v.variability)
    causality = ElementTree.SubElement(element, next(t for t, c in CAUSALITIES.items() if c == v.causality))
    data_type = ElementTree.SubElement(causality, v.type)
    if v.unit is not None:
        data_type.set("unit", v.unit)
    if v.start is not None:
        integral = not v.type.startswith("Float") and v.start.is_integer()
        data_type.set("start", str(int(v.start)) if integral else repr(v.start))
    if v.dimensions:
        dimensions = ElementTree.SubElement(causality, "Dimensions")
        for kind, value in v.dimensions:
            ElementTree.SubElement(dimensions, "Dimension", {kind: str(value)})


# -- the canonical description of a served slave -------------------------------------------------------------
def _axes(prefix: str, suffix: str = "") -> tuple[str, ...]:
    return tuple(f"{prefix}_{axis}{suffix}" for axis in "xyz")


# (mapping quantity, variable names, unit) in value-reference order
CANONICAL_INPUTS = (("time", ("time_s",), "s"), ("position", _axes("position", "_m"), "m"),
                    ("rotation", tuple(f"rotation_{i}{j}" for i in "123" for j in "123"), "1"),
                    ("velocity", _axes("velocity", "_m_per_s"), "m/s"),
                    ("angular_velocity", _axes("angular_velocity", "_rad_per_s"), "rad/s"))
CANONICAL_PLANE_INPUTS = (("terrain_point", _axes("terrain_point", "_m"), "m"),
                          ("terrain_normal", _axes("terrain_normal"), "1"),
                          ("terrain_height", ("terrain_height_m",), "m"),
                          ("terrain_rim_points", ("terrain_rim_points",), "1"))
CANONICAL_WRENCH = (("force", _axes("force", "_N"), "N"), ("torque", _axes("torque", "_Nm"), "N.m"))
WRENCH_OUTPUTS = tuple(name for _, names, _ in CANONICAL_WRENCH for name in names)
RADIUS_PARAMETER, WIDTH_PARAMETER = "wheel_radius_m", "wheel_width_m"
# an input's start: the wheel at rest, unrotated, on a level plane (its centre one radius above it)
_INPUT_STARTS = {"rotation_11": 1.0, "rotation_22": 1.0, "rotation_33": 1.0, "terrain_normal_z": 1.0}


def canonical_description(name: str, uuid, host: str, port: int, diagnostics, needs_plane: bool,
                          wheel_radius_m: float, wheel_width_m: float, op_modes=("NRT", "SRT"),
                          time_resolution: tuple[int, int] = (1, 1000)) -> SlaveDescription:
    """The description of a slave served by ``cosim serve``: the contract's inputs (the plane's if
    ``needs_plane``), the wrench and ``diagnostics`` (cosim.contract.Diagnostic: name, unit, description) as
    outputs, the served wheel's radius and width as parameters; all Float64, value references from 1.
    ``time_resolution`` is recommended, not fixed: the server takes any CFG_time_res."""
    inputs = CANONICAL_INPUTS + (CANONICAL_PLANE_INPUTS if needs_plane else ())
    starts = {**_INPUT_STARTS, "position_z_m": float(wheel_radius_m)}  # the rim touching the plane
    rows = [(n, "input", unit, starts.get(n, 0.0), "") for _, names, unit in inputs for n in names]
    rows += [(n, "output", unit, None, "") for _, names, unit in CANONICAL_WRENCH for n in names]
    rows += [(d.name, "output", d.unit, None, d.description) for d in diagnostics]
    rows += [(RADIUS_PARAMETER, "parameter", "m", float(wheel_radius_m), "served wheel's radius (informative)"),
             (WIDTH_PARAMETER, "parameter", "m", float(wheel_width_m), "served wheel's width (informative)")]
    variables = tuple(DcpVariable(n, vr, causality, "float64", unit, start, text, _DEFAULT_VARIABILITY[causality])
                      for vr, (n, causality, unit, start, text) in enumerate(rows, start=1))
    return SlaveDescription(name=name, uuid=str(uuid_module.UUID(str(uuid))), op_modes=frozenset(op_modes),
                            control_host=host, control_port=int(port), time_resolutions=(tuple(time_resolution),),
                            variables=variables, description=f"contact slave {name}, served by cosim serve "
                                                             f"(pose -> wrench contract)")


def canonical_mapping(description: SlaveDescription) -> dict:
    """The YAML mapping (``inputs``, ``outputs``, ``diagnostics``, as an FMU's) of a description with the
    canonical variables: the plane's inputs where present, every output after the wrench a diagnostic
    under its own name."""
    present = {v.name for v in description.variables}
    inputs = {}
    for quantity, names, _ in CANONICAL_INPUTS + CANONICAL_PLANE_INPUTS:
        if set(names) <= present:
            inputs[quantity] = names[0] if len(names) == 1 else list(names)
    if "rotation" in inputs:
        inputs["rotation"] = {"variables": inputs["rotation"], "form": "body_to_world"}
    outputs = {quantity: list(names) for quantity, names, _ in CANONICAL_WRENCH}
    diagnostics = {v.name: v.name for v in description.variables
                   if v.causality == "output" and v.name not in WRENCH_OUTPUTS}
    return {"inputs": inputs, "outputs": outputs, "diagnostics": diagnostics}
