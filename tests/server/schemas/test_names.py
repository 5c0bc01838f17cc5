"""The one rule for dataset and scene names (server.schemas.names.check_name)."""

from __future__ import annotations

import pytest

from server.schemas.names import NAME_MAX, check_name


@pytest.mark.parametrize("name", ["a", "train", "Shelf 2 - run_3.b", "0001", "x" * NAME_MAX, "a.b", "_x", "-x"])
def test_safe_names_pass_unchanged(name: str) -> None:
    assert check_name(name) == name


@pytest.mark.parametrize(
    ("name", "needle"),
    [
        ("", "empty"),
        ("x" * (NAME_MAX + 1), f"at most {NAME_MAX}"),
        ("../../..", "'/'"),
        ("a/b", "'/'"),
        ("a\\b", "'\\\\'"),
        ("..", "start with '.'"),
        (".hidden", "start with '.'"),
        (" lead", "start with '.' or a space"),
        ("tail ", "end with '.' or a space"),
        ("dot.", "end with '.'"),
        ("tab\there", "U+0009"),
        ("nul\x00", "U+0000"),
        ("café", "'é'"),
        ("a:b", "':'"),
        ("CON", "reserved"),
        ("nul.txt", "reserved"),
        ("com1", "reserved"),
    ],
)
def test_unsafe_names_say_what_is_wrong(name: str, needle: str) -> None:
    with pytest.raises(ValueError, match=None) as caught:
        check_name(name)
    assert needle in str(caught.value), str(caught.value)


def test_console_is_not_a_reserved_name() -> None:
    assert check_name("console") == "console" and check_name("com10") == "com10"
