"""Guidance sub-commands; filled in as the guidance issues land."""


def register(sub, scenario_arg):
    """Add the guidance sub-commands to the parser."""
