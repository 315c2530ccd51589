"""The animation's view: world-to-screen fitting, what the viewer controls, the layout.

Constants shared by the scene, the window and the export (layers, colours,
speeds, text sizes) live here too.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.errors import BeliefsimError
from beliefsim.viz import _mpl
from beliefsim.viz._mpl import rgb

Array = NDArray[np.float64]
RGB = tuple[int, int, int]

#: Layers toggled by the keys 1-9, in that order.
LAYERS = (
    "truth",
    "estimate",
    "measurements",
    "ellipse",
    "trail",
    "grid",
    "hud",
    "legend",
    "particles",
)

BG: RGB = (252, 252, 250)
GRID: RGB = (226, 226, 222)
GRID_TEXT: RGB = (70, 70, 70)
PANEL: RGB = (240, 240, 236)
TRUTH: RGB = (34, 34, 34)
MEASURE: RGB = (214, 39, 40)
WRONG: RGB = (192, 0, 192)  # a measurement paired with the wrong landmark
PRIOR: RGB = (255, 127, 14)
LANDMARK: RGB = (230, 180, 0)
SERIES: tuple[RGB, ...] = tuple(rgb(c) for c in _mpl.SERIES)  # the figures' estimate colours

#: Simulated seconds per real second by default: q1 (100 s) plays in about 20 s.
DEFAULT_SPEED = 5.0
#: How long (display seconds of simulated time) a measurement's cue stays on screen.
CUE_SECONDS = 0.6

#: The keys the window answers, as its HUD lists them.
WINDOW_KEYS = "space pause  \u2190/\u2192 event  +/- speed  1-9 layers  r restart  s PNG  q quit"

#: Text sizes (px): HUD and legend, tick labels; line heights follow the font.
TEXT_SIZE = 14
TICK_SIZE = 13
PAD = 6


def _font_path() -> str | None:
    """DejaVu Sans from matplotlib's own data (a core dependency), without importing it.

    pygame's built-in bitmap-hinted font spaces letters unevenly at small sizes
    ("ground tru th"); DejaVu is the face the figures use. None: pygame's default.
    """
    import importlib.util

    spec = importlib.util.find_spec("matplotlib")
    for root in (spec.submodule_search_locations or []) if spec else []:
        path = os.path.join(root, "mpl-data", "fonts", "ttf", "DejaVuSans.ttf")
        if os.path.isfile(path):
            return path
    return None


def require_pygame() -> Any:
    """Import pygame-ce, or fail with the command that installs it."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        raise BeliefsimError(
            "the animation needs pygame-ce: pip install 'beliefsim[viz]'"
        ) from None
    return pygame


def _mix(c: RGB, bg: RGB, a: float) -> RGB:
    """Colour c faded toward bg: a = 1 is c, a = 0 is the background."""
    return (
        int(bg[0] + (c[0] - bg[0]) * a),
        int(bg[1] + (c[1] - bg[1]) * a),
        int(bg[2] + (c[2] - bg[2]) * a),
    )


def nice_step(span: float, target: int = 8) -> float:
    """A 1-2-5 step giving about ``target`` ticks over ``span``."""
    raw = span / max(target, 1)
    mag = 10.0 ** math.floor(math.log10(raw)) if raw > 0 else 1.0
    for m in (1.0, 2.0, 5.0, 10.0):
        if raw <= m * mag:
            return m * mag
    return 10.0 * mag


Rect = tuple[int, int, int, int]  # x, y, width, height (px)


@dataclass
class View:
    """World (m, y up) to screen (px, y down): ``bounds`` fitted into ``area`` with margins.

    ``area`` is the part of the ``size`` window the world may use (default: all of
    it); the overlays (HUD, legend) sit outside it, so they never hide the world.
    """

    bounds: tuple[float, float, float, float]  # xmin, xmax, ymin, ymax
    size: tuple[int, int]
    margin: int = 56
    area: Rect | None = None
    scale: float = field(init=False)
    ox: float = field(init=False)
    oy: float = field(init=False)

    def __post_init__(self) -> None:
        self.fit(self.size, self.area)

    def fit(self, size: tuple[int, int], area: Rect | None = None) -> None:
        self.size = size
        self.area = area or (0, 0, size[0], size[1])
        ax, ay, aw, ah = self.area
        xmin, xmax, ymin, ymax = self.bounds
        w, h = max(aw - 2 * self.margin, 50), max(ah - 2 * self.margin, 50)
        self.scale = min(w / max(xmax - xmin, 1e-9), h / max(ymax - ymin, 1e-9))
        cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
        self.ox = ax + aw / 2 - self.scale * cx
        self.oy = ay + ah / 2 + self.scale * cy

    def px(self, x: float, y: float) -> tuple[int, int]:
        return round(self.ox + self.scale * x), round(self.oy - self.scale * y)

    def pts(self, xy: Array) -> list[tuple[int, int]]:
        sx = np.rint(self.ox + self.scale * xy[:, 0]).astype(int)
        sy = np.rint(self.oy - self.scale * xy[:, 1]).astype(int)
        return list(zip(sx.tolist(), sy.tolist(), strict=True))

    def world(self, px: int, py: int) -> tuple[float, float]:
        return (px - self.ox) / self.scale, (self.oy - py) / self.scale


@dataclass
class ViewState:
    """What the viewer controls: layers on, speed, paused, the playback clock."""

    layers: dict[str, bool] = field(default_factory=lambda: dict.fromkeys(LAYERS, True))
    speed: float = DEFAULT_SPEED
    paused: bool = False
    play_time: float = 0.0
    #: A line of the HUD that its caller keeps current (``drive``: the wheel rates).
    status: str = ""


@dataclass(frozen=True)
class Layout:
    """Where each part of a frame goes (px): the world never shares pixels with a panel."""

    world: Rect
    hud: Rect
    legend: Rect
    #: the NEES strip under a legend in a column, where the column has room for it
    strip: Rect | None = None
