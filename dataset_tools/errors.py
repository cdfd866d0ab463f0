"""Errors that the command-line tools report as one line with exit code 2 (unusable input)."""


class InputError(Exception):
    """Input that cannot be used: a corrupt, truncated or inconsistent file, or a bad argument.

    The message names the file (when there is one) and the problem, on one line.
    """

    def __init__(self, problem: str, path: object | None = None):
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}" if path is not None else problem)
