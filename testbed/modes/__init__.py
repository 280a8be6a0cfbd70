"""Run modes: how a team shares what it knows. Each is a class behind the `Mode` interface
(modes/base.py); `testbed.plugins.MODES` names them: semantic, raw, oracle, none, any
package.module:ClassName, and installed plugins of the entry-point group testbed.modes."""
from testbed.modes.base import Mode

__all__ = ["Mode"]
