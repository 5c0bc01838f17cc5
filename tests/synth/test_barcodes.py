from __future__ import annotations

import numpy as np
import pytest

from synth.barcodes import check_digit, draw_ean13, ean13_modules

# The reader's own tables, typed from the GS1 General Specifications (EAN-13 symbol character encodation), not
# imported from the encoder: a wrong table there would otherwise decode its own mistakes correctly.
SPEC_L = {"0001101": 0, "0011001": 1, "0010011": 2, "0111101": 3, "0100011": 4, "0110001": 5, "0101111": 6,
          "0111011": 7, "0110111": 8, "0001011": 9}  # fmt: skip
SPEC_G = {"0100111": 0, "0110011": 1, "0011011": 2, "0100001": 3, "0011101": 4, "0111001": 5, "0000101": 6,
          "0010001": 7, "0001001": 8, "0010111": 9}  # fmt: skip
SPEC_R = {"1110010": 0, "1100110": 1, "1101100": 2, "1000010": 3, "1011100": 4, "1001110": 5, "1010000": 6,
          "1000100": 7, "1001000": 8, "1110100": 9}  # fmt: skip
SPEC_FIRST_DIGIT = {"LLLLLL": 0, "LLGLGG": 1, "LLGGLG": 2, "LLGGGL": 3, "LGLLGG": 4, "LGGLLG": 5, "LGGGLG": 6,
                    "LGLGLG": 7, "LGLGGL": 8, "LGGLGL": 9}  # fmt: skip


def decode(modules: str) -> str:
    """An independent reader: guard bars, then 12 digit patterns; the parity of the left half gives digit 1."""
    assert modules[:3] == "101" and modules[45:50] == "01010" and modules[-3:] == "101"
    left = [modules[3 + 7 * i : 10 + 7 * i] for i in range(6)]
    right = [modules[50 + 7 * i : 57 + 7 * i] for i in range(6)]
    digits, parity = [], ""
    for code in left:
        if code in SPEC_L:
            digits.append(SPEC_L[code])
            parity += "L"
        else:
            digits.append(SPEC_G[code])
            parity += "G"
    digits += [SPEC_R[code] for code in right]
    return str(SPEC_FIRST_DIGIT[parity]) + "".join(map(str, digits))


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
