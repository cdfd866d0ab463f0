"""The one error type of the robots package."""


class RobotDescriptionError(Exception):
    """A robot description is missing, incomplete or inconsistent. The message is one line."""
