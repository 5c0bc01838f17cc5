"""EAN-13 barcodes: check digit and the real bar pattern (95 modules), drawn with Pillow."""

from __future__ import annotations

from PIL import Image, ImageDraw, ImageFont

L_CODES = ("0001101", "0011001", "0010011", "0111101", "0100011", "0110001", "0101111", "0111011", "0110111", "0001011")
R_CODES = tuple("".join("1" if b == "0" else "0" for b in code) for code in L_CODES)
G_CODES = tuple(code[::-1] for code in R_CODES)
PARITY = ("LLLLLL", "LLGLGG", "LLGGLG", "LLGGGL", "LGLLGG", "LGGLLG", "LGGGLG", "LGLGLG", "LGLGGL", "LGGLGL")


def check_digit(first12: str) -> str:
    """The EAN-13 check digit of 12 digits (weights 1, 3, 1, 3, … from the left)."""
    if len(first12) != 12 or not first12.isdigit():
        raise ValueError(f"EAN-13 needs 12 digits before the check digit, got {first12!r}")
    total = sum(int(d) * (3 if i % 2 else 1) for i, d in enumerate(first12))
    return str((10 - total % 10) % 10)


def ean13_modules(code: str) -> str:
    """The 95 modules ('1' bar, '0' space) of a 13-digit EAN code with a valid check digit."""
    if len(code) != 13 or not code.isdigit() or check_digit(code[:12]) != code[12]:
        raise ValueError(f"not a valid EAN-13 code: {code!r}")
    parity = PARITY[int(code[0])]
    left = "".join((L_CODES if p == "L" else G_CODES)[int(d)] for p, d in zip(parity, code[1:7], strict=True))
    right = "".join(R_CODES[int(d)] for d in code[7:])
    return "101" + left + "01010" + right + "101"


def draw_ean13(code: str, module_px: int = 3, height_px: int = 150) -> Image.Image:
    """A white label with the bars, 9 modules of quiet zone each side, and the digits underneath."""
    modules = ean13_modules(code)
    quiet = 9
    width = (len(modules) + 2 * quiet) * module_px
    image = Image.new("RGB", (width, height_px), "white")
    draw = ImageDraw.Draw(image)
    bar_h = int(height_px * 0.8)
    for i, m in enumerate(modules):
        if m == "1":
            x = (quiet + i) * module_px
            draw.rectangle((x, 0, x + module_px - 1, bar_h), fill="black")
    try:
        font: ImageFont.FreeTypeFont | ImageFont.ImageFont = ImageFont.truetype("DejaVuSans.ttf", int(height_px * 0.15))
    except OSError:
        font = ImageFont.load_default()
    draw.text((width / 2, bar_h + 2), code, fill="black", font=font, anchor="mt")
    return image
