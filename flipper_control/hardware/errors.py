"""The hardware core's errors: device and link errors under MaestroError; calibration apart."""


class MaestroError(Exception):
    """Base of every hardware-core error."""


class MaestroProtocolError(MaestroError):
    """Bytes that are not a valid Maestro command or reply."""


class MaestroTimeout(MaestroError):
    """The device did not answer in time."""


class SerialLinkError(MaestroError):
    """The serial port cannot be opened, or failed while in use."""


class CalibrationError(ValueError):
    """A calibration file is missing, malformed, or inconsistent (a file, not a device, error)."""
