"""The errors a user can cause, each with its one-line message and the command line's exit status.

Imports nothing, so that the command line can catch them before any heavy
module loads.
"""

from __future__ import annotations


class UserError(Exception):
    """An error the user can fix; its message is one line. ``exit_status``: the command line's."""

    exit_status = 2


class ScenarioError(UserError, ValueError):
    """A scenario file that cannot be used."""


class OutputError(UserError, ValueError):
    """An output path that cannot be written."""


class CampaignError(UserError, ValueError):
    """A campaign directory that does not fit the arguments."""


class SolveError(UserError, RuntimeError):
    """An off-line NLP that did not converge; the message says what was tried and what failed."""

    exit_status = 3
