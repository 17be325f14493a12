"""Contact slaves, one module per tier; each is pure physics functions plus a thin ContactSlave class.

``SLAVE_TYPES`` maps the YAML ``contact.type`` names to (slave class, parameter dataclass).
"""
from cosim.fmu import FmuConfig, FmuSlave

from .bekker import BekkerParameters, BekkerSlave
from .penalty import PenaltyParameters, PenaltySlave
from .rigid import RigidParameters, RigidSlave
from .scm import ScmParameters, ScmSlave
from .zero import ZeroSlave

SLAVE_TYPES = {
    "rigid": (RigidSlave, RigidParameters),
    "penalty": (PenaltySlave, PenaltyParameters),
    "bekker": (BekkerSlave, BekkerParameters),
    "scm": (ScmSlave, ScmParameters),
    "none": (ZeroSlave, None),
    "fmu": (FmuSlave, FmuConfig),  # any FMI 2.0 / 3.0 co-simulation FMU (cosim.fmu)
}


def make_slave(contact_spec):
    """A slave instance for a cosim_app.config.ContactSpec."""
    slave_cls, params_cls = SLAVE_TYPES[contact_spec.type]
    if params_cls is None:
        return slave_cls()
    if slave_cls.info.uses_soil:
        return slave_cls(contact_spec.params, soil=contact_spec.soil)
    return slave_cls(contact_spec.params)
