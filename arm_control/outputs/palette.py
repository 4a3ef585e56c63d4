"""One colour per controller, from Okabe and Ito's colour-blind-safe palette, for every figure
and recording (M. Okabe and K. Ito, "Color Universal Design", 2008)."""

from __future__ import annotations

#: The palette, RGB 0-255: distinguishable under the common colour-vision deficiencies.
OKABE_ITO = {
    "orange": (230, 159, 0),
    "sky_blue": (86, 180, 233),
    "bluish_green": (0, 158, 115),
    "yellow": (240, 228, 66),
    "blue": (0, 114, 178),
    "vermillion": (213, 94, 0),
    "reddish_purple": (204, 121, 167),
    "black": (0, 0, 0),
}
#: The ladder's colours; the reference and the limits are grey.
CONTROLLER = {
    "pd": "orange",
    "smc": "sky_blue",
    "nnsmc_no_de": "reddish_purple",
    "nnsmc": "blue",
    "afsmc": "vermillion",
    "mpc": "bluish_green",
    "oracle": "black",
    "afsmc_plan": "yellow",
}
#: The rest of the palette, in order, for names outside the ladder (ablation variants).
_SPARE = ("yellow", "blue", "sky_blue", "orange", "reddish_purple", "bluish_green")
#: A line style per controller, so that lines that coincide still show (dashes over solid).
DASHES = {"oracle": (0, (4, 3)), "smc": (0, (1, 2)), "nnsmc": (0, (6, 2, 1, 2))}


def rgb(name: str, index: int = 0, *, dark: bool = False) -> tuple[int, int, int]:
    """The controller's colour, RGB 0-255; on a dark background black turns light grey.

    Args:
        name: the controller.
        index: its place in its figure, which picks a spare colour for unknown names.
        dark: for a dark background (the rerun viewer).
    """
    key = CONTROLLER.get(name, _SPARE[index % len(_SPARE)])
    if dark and key == "black":
        return (220, 220, 220)
    return OKABE_ITO[key]


def mpl(name: str, index: int = 0) -> tuple[float, float, float]:
    """The same colour for matplotlib, RGB 0-1."""
    r, g, b = rgb(name, index)
    return (r / 255, g / 255, b / 255)
