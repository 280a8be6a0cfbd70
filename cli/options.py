"""Option types shared by the commands."""
from __future__ import annotations

import math

import click


class FiniteFloatRange(click.FloatRange):
    """A float range that also refuses NaN and infinity (a NaN passes every comparison)."""

    name = "finite float range"

    def convert(self, value, param, ctx):
        rv = super().convert(value, param, ctx)
        if not math.isfinite(rv):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return rv


class BadInput(click.ClickException):
    """A file or value the user gave that the command cannot use: one line, exit 2."""

    exit_code = 2
