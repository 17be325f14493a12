"""Remote slaves over the Distributed Co-Simulation Protocol (DCP 1.0, Modelica Association) on UDP/IPv4.

Modules: `pdu` (the protocol's constants and PDUs: encode, strict decode, the per-step Data fast path),
`description` (dcpSlaveDescription XML and .dcpx read/write), `server` (host a slave of this project as a DCP
slave), `remote` (the master side: a ContactSlave driving a remote DCP slave). Like the rest of `cosim/`, this
knows the contract, not the physics.
"""
