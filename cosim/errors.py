"""User-facing errors: each carries a one-line message naming what is wrong and where."""


class CosimError(Exception):
    """Base of the errors the CLI reports as one line, without a traceback."""


class ConfigError(CosimError):
    """Bad scenario input; the message starts with the YAML key path."""

    def __init__(self, path: str, message: str):
        self.path = path
        super().__init__(f"{path}: {message}" if path else message)


class SimulationError(CosimError):
    """A run that cannot go on; the message names the wheel or slave and the simulation time."""
