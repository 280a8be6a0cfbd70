"""The team key: where it comes from, and the rule that it is never written anywhere.

In order: the file named by comms.key_file, else the environment variable TESTBED_TEAM_KEY,
else a random key drawn for this run alone (secrets.token_bytes), which the radio holds in
memory and no output file records. Tags have a fixed length, so which key is used changes no
bit count and no metric: a per-run key keeps fixed-seed results reproducible."""
from __future__ import annotations

import os
import secrets
from pathlib import Path

KEY_ENV = "TESTBED_TEAM_KEY"
MIN_KEY_BYTES = 16     # 128 bits: below that a key is guessable
RANDOM_KEY_BYTES = 32  # HMAC-SHA256's output size, as RFC 2104 advises


def _from_file(path: str) -> bytes:
    try:
        key = Path(path).expanduser().read_bytes()
    except OSError as e:
        raise ValueError(f"cannot read the team key file {path}: {e.strerror or e}") from None
    return key.rstrip(b"\r\n")   # a key written by `echo` or an editor keeps its newline out


def _from_env() -> bytes | None:
    value = os.environ.get(KEY_ENV, "")
    return os.fsencode(value) if value else None


def _checked(key: bytes, where: str) -> bytes:
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f"the team key in {where} has {len(key)} bytes, at least {MIN_KEY_BYTES} needed")
    return key


def key_source_check(key_file: str = "") -> None:
    """Raise ValueError (one line) if the key source a run would use holds no usable key (none
    at all is fine: a random key is drawn). Config validation checks comms.key_file; call this
    before writing anything to check $TESTBED_TEAM_KEY as well."""
    if key_file:
        _checked(_from_file(key_file), key_file)
    elif (env := _from_env()) is not None:
        _checked(env, f"${KEY_ENV}")


def team_key(key_file: str = "") -> bytes:
    """The team key for this run (see the module's docstring for the order)."""
    if key_file:
        return _checked(_from_file(key_file), key_file)
    env = _from_env()
    if env is not None:
        return _checked(env, f"${KEY_ENV}")
    return secrets.token_bytes(RANDOM_KEY_BYTES)
