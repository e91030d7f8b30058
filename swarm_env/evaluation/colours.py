"""One colour per policy, the same in every plot of a board and of its web page.

``PALETTE`` holds 24 colours that differ pairwise by at least 25 in CIELAB (Delta E 1976): matplotlib's tab10
without its red (kept for the theta line of the v0 plots, ``THETA_COLOUR``), then 15 colours added greedily, each
the farthest from those before it and from that red, with lightness L* between 28 and 78 so that each shows on the
white page. A board gives its policies colours in one fixed order (the order it ran them), so a policy keeps its
colour whatever it ranks and whichever plot it is in; past 24 policies the palette repeats with a dashed line
style (``policy_styles``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

PALETTE: tuple[str, ...] = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
    "#0000ff", "#ff1eff", "#3c4b00", "#690fb4", "#f0b478", "#ff0078", "#96c387", "#87004b", "#0078ff",
    "#965a00", "#ff8787", "#00785a", "#c300a5", "#d2b4e1", "#00d200",
)
"""24 distinct colours, hex sRGB (module docstring)."""
THETA_COLOUR = "#d62728"
"""matplotlib's tab:red, which no policy gets: the theta (safe bound) line of the v0 plots."""
LINE_STYLES = ("-", "--", ":")
"""Line styles of the first, second and third round of the palette."""


def policy_colours(policies: Sequence[str]) -> dict[str, str]:
    """``{policy: hex colour}`` in the given order (the k-th policy gets ``PALETTE[k % 24]``)."""
    return {p: PALETTE[k % len(PALETTE)] for k, p in enumerate(dict.fromkeys(policies))}


def policy_styles(policies: Sequence[str]) -> dict[str, tuple[str, str]]:
    """``{policy: (hex colour, line style)}``: a pair no other of up to 72 policies has."""
    return {p: (PALETTE[k % len(PALETTE)], LINE_STYLES[(k // len(PALETTE)) % len(LINE_STYLES)])
            for k, p in enumerate(dict.fromkeys(policies))}


def cielab(hex_colours: Sequence[str]) -> np.ndarray:
    """(K, 3) CIELAB (D65) coordinates of hex sRGB colours."""
    rgb = np.array([[int(h[i:i + 2], 16) / 255.0 for i in (1, 3, 5)] for h in hex_colours])
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    xyz = lin @ m.T / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > 0.008856, np.cbrt(xyz), 7.787 * xyz + 16.0 / 116.0)
    return np.stack([116.0 * f[:, 1] - 16.0, 500.0 * (f[:, 0] - f[:, 1]), 200.0 * (f[:, 1] - f[:, 2])], axis=1)
