from __future__ import annotations

import numpy as np
import pytest

from synth.barcodes import G_CODES, L_CODES, PARITY, R_CODES, check_digit, draw_ean13, ean13_modules


def decode(modules: str) -> str:
    """An independent reader: guard bars, then 12 digit patterns; the parity of the left half gives digit 1."""
    assert modules[:3] == "101" and modules[45:50] == "01010" and modules[-3:] == "101"
    left = [modules[3 + 7 * i : 10 + 7 * i] for i in range(6)]
    right = [modules[50 + 7 * i : 57 + 7 * i] for i in range(6)]
    digits, parity = [], ""
    for code in left:
        if code in L_CODES:
            digits.append(L_CODES.index(code))
            parity += "L"
        else:
            digits.append(G_CODES.index(code))
            parity += "G"
    digits += [R_CODES.index(code) for code in right]
    return str(PARITY.index(parity)) + "".join(map(str, digits))


@pytest.mark.parametrize("code", ["4006381333931", "5901234123457", "0012345678905"])
def test_known_codes_round_trip(code: str) -> None:
    assert check_digit(code[:12]) == code[12]
    modules = ean13_modules(code)
    assert len(modules) == 95
    assert decode(modules) == code


def test_invalid_codes_are_refused() -> None:
    with pytest.raises(ValueError, match="not a valid EAN-13"):
        ean13_modules("4006381333932")
    with pytest.raises(ValueError, match="12 digits"):
        check_digit("12345")


def test_drawn_bars_follow_the_modules() -> None:
    image = np.asarray(draw_ean13("4006381333931", module_px=2, height_px=100).convert("L"))
    row = image[10]
    sampled = "".join("1" if row[(9 + i) * 2] < 128 else "0" for i in range(95))
    assert sampled == ean13_modules("4006381333931")
