"""Errors of the robot description."""


class DescriptionError(ValueError):
    """A URDF that cannot be built or read (names the element and what is wrong)."""
