"""The application on top of the co-simulation core: YAML scenarios, rigs and experiments, their
composition from the registry of masters and tiers, the ``cosim`` command, validation and FMU
build/export. The core (``cosim``) imports nothing from here."""
