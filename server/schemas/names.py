"""The one rule for dataset and scene names, which become folder and file names in every export and import.

A name is 1 to 100 characters of ASCII letters, digits, ``.``, ``_``, ``-`` and space; it does not start with
``.`` or a space and does not end with a space or ``.``; and it is not one of Windows' reserved device names
(``CON``, ``PRN``, ``AUX``, ``NUL``, ``COM1``–``COM9``, ``LPT1``–``LPT9``, in any case, with or without an
extension). So a name never holds a path separator, never is or starts ``.`` / ``..`` (no hidden files, no
climbing out of an export folder), never trims to something else on Windows or in zip tools, and means the same
folder on Linux, macOS and Windows. Letters outside ASCII are refused on purpose: Unicode normalisation (macOS
stores NFD) would make one name two different folders.
"""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import AfterValidator, Field

NAME_MAX = 100
NAME_CHARACTERS = "letters A-Z a-z, digits, '.', '_', '-' and space"
_ALLOWED = re.compile(r"[A-Za-z0-9._ -]+")
_RESERVED = re.compile(r"(CON|PRN|AUX|NUL|COM[1-9]|LPT[1-9])(\..*)?", re.IGNORECASE)


def check_name(value: str) -> str:
    """``value`` if it is a safe dataset or scene name (the module's rule), else ValueError saying what is wrong.

    Pydantic reports the ValueError as a 422 naming the field; the CLI and the importers call it directly.
    """
    if not isinstance(value, str):
        raise ValueError("must be a text")
    if not value:
        raise ValueError("must not be empty")
    if len(value) > NAME_MAX:
        raise ValueError(f"must be at most {NAME_MAX} characters (it has {len(value)})")
    bad = sorted({c for c in value if not _ALLOWED.fullmatch(c)})
    if bad:
        shown = ", ".join(repr(c) if c.isprintable() else f"U+{ord(c):04X}" for c in bad[:5])
        raise ValueError(f"may only hold {NAME_CHARACTERS}; {shown} is not allowed")
    if value[0] in ". ":
        raise ValueError("must not start with '.' or a space")
    if value[-1] in ". ":
        raise ValueError("must not end with '.' or a space")
    if _RESERVED.fullmatch(value):
        raise ValueError(f"{value!r} is a reserved device name on Windows")
    return value


SafeName = Annotated[
    str,
    Field(
        min_length=1,
        max_length=NAME_MAX,
        description=f"1-{NAME_MAX} characters: {NAME_CHARACTERS}; not starting with '.' or a space, not ending "
        "with '.' or a space (it names folders and files in exports)",
        examples=["train-2026_01"],
    ),
    AfterValidator(check_name),
]
