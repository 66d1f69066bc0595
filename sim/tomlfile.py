"""TOML input files (scenarios, sweeps, CAN mappings) read with one-line errors."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from rssbench.errors import InputError


def parse_toml(raw: bytes, source: str) -> dict[str, Any]:
    """The table of the UTF-8 TOML text ``raw`` (a byte-order mark, as some Windows editors
    write, is allowed); ``source`` names it in the error."""
    try:
        return tomllib.loads(raw.decode("utf-8-sig"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{source}: not valid TOML: {exc}") from None


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The table of the TOML file ``path``; ``what`` says what it should have been (an error
    names the file and that, e.g. "no such sweep file")."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such {what}")
    return parse_toml(path.read_bytes(), str(path))
