"""Every configuration key is read by the code: a key that nothing reads would let a user set it
and see nothing change. A key counts as read where the source accesses it as an attribute
(`.name`), names it as a string or passes it as a keyword argument; its declaration alone does
not count."""
import re
from pathlib import Path

from testbed import config, config_index

ROOT = Path(__file__).resolve().parents[1]


def _source() -> str:
    files = list((ROOT / "testbed").rglob("*.py")) + list((ROOT / "cli").rglob("*.py"))
    return "\n".join(p.read_text() for p in files)


def test_every_config_key_is_read_somewhere():
    src = _source()
    unread = []
    for key in config_index.keys(config.Config):
        name = re.escape(key.path.rsplit(".", 1)[-1])
        if not re.search(rf"\.{name}\b|[\"']{name}[\"']|\b{name}=", src):
            unread.append(key.path)
    assert unread == [], f"config keys nothing reads: {unread}"
