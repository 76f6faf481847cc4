"""The gait core's error (as model/errors.py, hardware/errors.py and bag/errors.py)."""


class GaitError(ValueError):
    """Gait parameters or a preset file that cannot be used; the text says why."""
