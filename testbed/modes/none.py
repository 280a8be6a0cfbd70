"""No radio: every robot works alone (the lower bound)."""
from testbed.modes.base import Mode


class NoRadio(Mode):
    """The base behaviour: own knowledge, nothing sent."""
