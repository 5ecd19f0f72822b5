"""Errors every subpackage may raise, in a leaf module so that nothing imports ``wheelintent.cli`` upward."""

from __future__ import annotations


class CliError(Exception):
    """An error a command reports to the user as one line, with an exit status."""

    def __init__(self, message: str, status: int = 1) -> None:
        super().__init__(message)
        self.status = status
