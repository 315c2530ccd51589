"""The animation's drawing: a frame is a function of (records, event index, view state).

The window (``window``) and the GIF/MP4 export (``export``) call the same
``Scene.draw``, so any frame can be rendered alone, headless. Everything is
read from run records: truth and estimate paths, robots, the measurement a
sensor reported (the position a linear sensor implies; the range/bearing ray
from the estimated robot), the 95% covariance ellipse now and a fading trail of
the ellipses at every predict and update, and a HUD.

Display time: a predict row of step k is shown at t = k T, an update row half
a step later, so a measurement visibly arrives after its prediction.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.analysis.geometry import ellipse_points, measurement_points
from beliefsim.errors import BeliefsimError
from beliefsim.gaussian import ellipse_area
from beliefsim.metrics import ellipse_scale
from beliefsim.record.model import EVENTS, UPDATE, RunRecord
from beliefsim.viz import _mpl
from beliefsim.viz._mpl import rgb

if TYPE_CHECKING:
    import pygame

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


class Scene:
    """Everything needed to draw any frame of one or several records over one truth."""

    def __init__(
        self,
        records: Sequence[tuple[str, RunRecord]],
        confidence: float = 0.95,
        exaggerate: float = 1.0,
        size: tuple[int, int] = (1000, 760),
        particles: Sequence[Any] | None = None,
        keys_help: str = WINDOW_KEYS,
        status_line: bool = False,
    ) -> None:
        if not records:
            raise BeliefsimError("animate: expected at least one record")
        base = records[0][1]
        for label, rec in records[1:]:
            if rec.k.shape != base.k.shape or not np.array_equal(rec.truth, base.truth):
                raise BeliefsimError(
                    f"{label}: expected the same truth as {records[0][0]} "
                    "(same scenario and seed), got a different one"
                )
        if not exaggerate > 0:
            raise BeliefsimError(f"--exaggerate: expected a positive number, got {exaggerate}")
        self.records = list(records)
        self.base = base
        self.confidence = confidence
        self.exaggerate = exaggerate
        self.c = ellipse_scale(confidence, 2)
        self.particles = (
            list(particles) if particles is not None else [rec.particles for _, rec in records]
        )
        sc = base.scenario
        self.dt = sc.dt
        self.heading = "theta" in sc.state_names
        self.t_disp = base.k * sc.dt + np.where(base.event == UPDATE, 0.5 * sc.dt, 0.0)
        self.duration = float(self.t_disp[-1])
        self.ends = base.step_end()
        self.meas = {m.row: (m.point, m.origin) for m in measurement_points(base)}
        self.updates = np.flatnonzero(base.event == UPDATE)
        self.landmarks = [s.landmark for s in sc.sensors if s.type == "range_bearing"]
        pts = [base.truth[:, :2]] + [r.mean[:, :2] for _, r in records]
        if self.meas:
            pts.append(np.array([p for p, _ in self.meas.values()]))
        if self.landmarks:
            pts.append(np.array(self.landmarks, dtype=np.float64))
        allp = np.concatenate(pts)
        lo = np.percentile(allp, 0.5, axis=0)
        hi = np.percentile(allp, 99.5, axis=0)
        core = np.concatenate(pts[: 1 + len(records)])
        lo = np.minimum(lo, core.min(axis=0))
        hi = np.maximum(hi, core.max(axis=0))
        pad = 0.06 * max(float((hi - lo).max()), 1e-3)
        self.keys_help = keys_help
        self.status_line = status_line
        self._fonts: dict[int, Any] = {}
        self.view = View((lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad), size, margin=28)
        self.layout = self.fit(size)
        self._ellipses: dict[tuple[int, int, int], Array] = {}

    # ---------------------------------------------------------------- timeline

    @property
    def n_events(self) -> int:
        return len(self.t_disp)

    def event_at(self, play_time: float) -> int:
        """The last event shown by display time ``play_time``."""
        return max(0, int(np.searchsorted(self.t_disp, play_time, side="right")) - 1)

    def frame_times(self, fps: float, speed: float) -> Array:
        """Display time of each exported frame: the whole run at ``speed``, ``fps`` frames/s."""
        n = max(1, math.ceil(self.duration / speed * fps) + 1)
        times: Array = np.minimum(np.arange(n) * (speed / fps), self.duration)
        return times

    # ---------------------------------------------------------------- drawing

    def font(self, size: int) -> Any:
        pygame = require_pygame()
        if size not in self._fonts:
            if not pygame.font.get_init():
                pygame.font.init()
            self._fonts[size] = pygame.font.Font(_font_path(), size)
        return self._fonts[size]

    def hud_lines_max(self) -> int:
        """The most lines the HUD shows: title, keys, [status], three per record at an update."""
        return 2 + int(self.status_line) + 3 * len(self.records)

    def _hud_width(self, f: Any) -> int:
        """The widest HUD line the records can produce (a template at the widest numbers)."""
        label = max((lab for lab, _ in self.records), key=len) if len(self.records) > 1 else ""
        sc = self.base.scenario
        widest = [
            f"{sc.name}  seed {sc.seed}   t = {sc.steps * sc.dt:7.3f} s   step {sc.steps}/"
            f"{sc.steps}   event: predict   speed 500x   PAUSED",
            self.keys_help,
            f"{label + ': ' if label else ''}measurement at k={sc.steps}: trace(P) 0.0000 -> "
            "0.0000 (-00.0%)",
            "95% area 0.0000 -> 0.0000 m^2 (-00.0%)",
            "innovation range +0.000, bearing +0.000   NIS 00.000",
        ]
        return int(max(f.size(t)[0] for t in widest)) + 2 * PAD

    def fit(self, size: tuple[int, int]) -> Layout:
        """Lay out a ``size`` frame so that no panel covers the world.

        Two candidates: the HUD and legend in a band across the top (side by side
        when both fit, else one above the other), or in a column on the right (the
        HUD above the legend); the one that leaves the world the larger scale wins.
        Panels are sized for the most the HUD can show, so the world does not move
        while playing; every record count and window size gets the same rule.
        """
        W, H = size
        f = self.font(TEXT_SIZE)
        lh = f.get_linesize()
        hud_w, hud_h = self._hud_width(f), lh * self.hud_lines_max() + 2 * PAD
        items = self._legend_items()
        leg_w = 34 + max(f.size(t)[0] for _, t, _ in items) + PAD
        leg_h = lh * (len(items) + 1) + 2 * PAD
        candidates = []
        if hud_w + leg_w + 3 * PAD <= W:  # top band, side by side
            band = max(hud_h, leg_h) + 2 * PAD
            hud = (PAD, PAD, W - leg_w - 3 * PAD, hud_h)
            candidates.append(
                Layout((0, band, W, H - band), hud, (W - leg_w - PAD, PAD, leg_w, leg_h))
            )
        band = hud_h + leg_h + 3 * PAD  # top band, stacked
        hud = (PAD, PAD, W - 2 * PAD, hud_h)
        legend = (PAD, hud_h + 2 * PAD, min(leg_w, W - 2 * PAD), leg_h)
        candidates.append(Layout((0, band, W, H - band), hud, legend))
        if leg_w + 2 * PAD < W:  # HUD across the top, the legend in a column below it
            band, x = hud_h + 2 * PAD, W - leg_w - PAD
            hud = (PAD, PAD, W - 2 * PAD, hud_h)
            world = (0, band, W - leg_w - 2 * PAD, H - band)
            candidates.append(Layout(world, hud, (x, band, leg_w, leg_h)))
        col = max(hud_w, leg_w) + 2 * PAD  # right column
        if col < W:
            x = W - col + PAD
            hud, legend = (x, PAD, col - 2 * PAD, hud_h), (x, hud_h + 2 * PAD, col - 2 * PAD, leg_h)
            candidates.append(Layout((0, 0, W - col, H), hud, legend))
        best, best_scale = candidates[0], -1.0
        for c in candidates:
            x, y, w, h = c.world
            c = Layout((x, y, max(w, 1), max(h, 1)), c.hud, c.legend)
            self.view.fit(size, c.world)
            if self.view.scale > best_scale:
                best, best_scale = c, self.view.scale
        self.view.fit(size, best.world)
        self.layout = best
        return best

    def draw(self, surf: pygame.Surface, e: int, state: ViewState) -> None:
        """Draw the frame of event row ``e`` (at playback time state.play_time) on ``surf``."""
        pygame = require_pygame()
        if surf.get_size() != self.view.size:
            self.fit(surf.get_size())
        L = state.layers
        surf.fill(BG)
        surf.set_clip(pygame.Rect(self.layout.world))  # the world stays in its own area
        if L["grid"]:
            self._grid(surf)
        base = self.base
        k = int(base.k[e])
        step_rows = self.ends[: k + 1]
        for M in self.landmarks:
            self._star(surf, self.view.px(float(M[0]), float(M[1])), 11)
        if L["measurements"]:
            self._measurements(surf, e)
        for i, (_, rec) in enumerate(self.records):
            col = SERIES[i % len(SERIES)]
            if L["particles"] and self.particles[i] is not None:
                self._particles(surf, self.particles[i], e, col)
            if L["trail"]:
                self._trail(surf, i, rec, e, col)
            if L["ellipse"]:
                pygame.draw.lines(surf, col, True, self.view.pts(self._ellipse(i, rec, e, 72)), 2)
            if L["estimate"]:
                rows = np.append(step_rows, e) if step_rows[-1] != e else step_rows
                if len(rows) > 1:
                    pygame.draw.lines(
                        surf, _mix(col, BG, 0.85), False, self.view.pts(rec.mean[rows, :2]), 2
                    )
                self._robot(surf, rec.mean[e], col, hollow=True)
        if L["truth"]:
            if len(step_rows) > 1:
                pygame.draw.lines(surf, TRUTH, False, self.view.pts(base.truth[step_rows, :2]), 2)
            self._robot(surf, base.truth[e], TRUTH, hollow=False)
        self._cue(surf, e, state)
        surf.set_clip(None)
        if L["hud"]:
            self._hud(surf, e, state)
        if L["legend"]:
            self._legend(surf, state)

    def _grid(self, surf: pygame.Surface) -> None:
        pygame = require_pygame()
        v = self.view
        ax, ay, aw, ah = self.layout.world
        x0, y1 = v.world(ax, ay)
        x1, y0 = v.world(ax + aw, ay + ah)
        step = nice_step(max(x1 - x0, y1 - y0), 10)
        f = self.font(TICK_SIZE)
        th = f.get_linesize()
        x = math.floor(x0 / step) * step
        while x <= x1:
            px, _ = v.px(x, 0.0)
            pygame.draw.line(surf, GRID, (px, ay), (px, ay + ah), 1)
            surf.blit(f.render(f"{x:g}", True, GRID_TEXT), (px + 3, ay + ah - th - 1))
            x += step
        y = math.floor(y0 / step) * step
        while y <= y1:
            _, py = v.px(0.0, y)
            pygame.draw.line(surf, GRID, (ax, py), (ax + aw, py), 1)
            surf.blit(f.render(f"{y:g}", True, GRID_TEXT), (ax + 3, py - th))
            y += step
        # scale bar, bottom left, a 1-2-5 length of about 1/6 of the width
        bar = nice_step((x1 - x0) / 6.0, 1)
        blen = int(bar * v.scale)
        bx, by = ax + 28, ay + ah - th - 14
        pygame.draw.line(surf, TRUTH, (bx, by), (bx + blen, by), 3)
        pygame.draw.line(surf, TRUTH, (bx, by - 5), (bx, by + 5), 2)
        pygame.draw.line(surf, TRUTH, (bx + blen, by - 5), (bx + blen, by + 5), 2)
        surf.blit(f.render(f"{bar:g} m", True, TRUTH), (bx + blen // 2 - 12, by - 20))

    def _star(self, surf: pygame.Surface, c: tuple[int, int], r: int) -> None:
        pygame = require_pygame()
        pts = []
        for i in range(10):
            a = math.pi / 2 + i * math.pi / 5
            rr = r if i % 2 == 0 else r * 0.45
            pts.append((c[0] + rr * math.cos(a), c[1] - rr * math.sin(a)))
        pygame.draw.polygon(surf, LANDMARK, pts)
        pygame.draw.polygon(surf, TRUTH, pts, 1)

    def _robot(self, surf: pygame.Surface, x: Array, col: RGB, hollow: bool) -> None:
        pygame = require_pygame()
        c = self.view.px(float(x[0]), float(x[1]))
        r = 9
        if hollow:
            pygame.draw.circle(surf, col, c, r, 2)
        else:
            pygame.draw.circle(surf, col, c, r)
        if self.heading:
            th = float(x[2])
            tip = (int(c[0] + 1.9 * r * math.cos(th)), int(c[1] - 1.9 * r * math.sin(th)))
            pygame.draw.line(surf, col if hollow else TRUTH, c, tip, 3)

    def _measurements(self, surf: pygame.Surface, e: int) -> None:
        pygame = require_pygame()
        shown = self.updates[self.updates <= e]
        for n, u in enumerate(shown[::-1].tolist()):
            p, origin = self.meas[u]
            a = max(0.18, 1.0 - 0.12 * n)
            col = _mix(MEASURE, BG, a)
            c = self.view.px(float(p[0]), float(p[1]))
            s = 5 if n else 7
            pygame.draw.line(surf, col, (c[0] - s, c[1] - s), (c[0] + s, c[1] + s), 2)
            pygame.draw.line(surf, col, (c[0] - s, c[1] + s), (c[0] + s, c[1] - s), 2)
            if origin is not None and n < 4:
                o = self.view.px(float(origin[0]), float(origin[1]))
                pygame.draw.line(surf, col, o, c, 2 if n == 0 else 1)
            if n > 40:
                break

    def _ellipse(self, i: int, rec: RunRecord, row: int, n: int) -> Array:
        """The world points of record i's ellipse at ``row`` (cached: every frame redraws
        the trail of the last 60 rows, each an eigen-decomposition otherwise)."""
        key = (i, row, n)
        pts = self._ellipses.get(key)
        if pts is None:
            pts = ellipse_points(
                rec.mean[row, :2], rec.cov[row, :2, :2], self.confidence, self.exaggerate, n=n
            )
            self._ellipses[key] = pts
        return pts

    def _trail(self, surf: pygame.Surface, i: int, rec: RunRecord, e: int, col: RGB) -> None:
        pygame = require_pygame()
        lo = max(0, e - 60)
        rows = range(lo, e)
        for r in rows:
            age = (e - r) / 60.0
            if rec.event[r] == UPDATE:
                c, w = _mix(col, BG, max(0.2, 0.9 - age)), 2
            else:
                c, w = _mix(PRIOR, BG, max(0.08, 0.55 - age)), 1
            P = rec.cov[r, :2, :2]
            if not np.isfinite(P).all() or P[0, 0] + P[1, 1] <= 0:
                continue
            pygame.draw.lines(surf, c, True, self.view.pts(self._ellipse(i, rec, r, 40)), w)

    def _particles(self, surf: pygame.Surface, cloud: Any, e: int, col: RGB) -> None:
        pygame = require_pygame()
        pts = cloud(e) if callable(cloud) else cloud[e]
        if pts is None or len(pts) == 0:
            return
        c = _mix(col, BG, 0.45)
        for p in self.view.pts(np.asarray(pts)[:, :2]):
            surf.set_at(p, c)
            pygame.draw.circle(surf, c, p, 1)

    def last_update(self, e: int) -> int | None:
        shown = self.updates[self.updates <= e]
        return int(shown[-1]) if len(shown) else None

    def _cue(self, surf: pygame.Surface, e: int, state: ViewState) -> None:
        pygame = require_pygame()
        u = self.last_update(e)
        if u is None:
            return
        age = state.play_time - float(self.t_disp[u])
        if u == e and (state.paused or age < CUE_SECONDS):
            p, _ = self.meas[u]
            c = self.view.px(float(p[0]), float(p[1]))
            grow = 0.0 if state.paused else min(1.0, max(0.0, age / CUE_SECONDS))
            pygame.draw.circle(surf, MEASURE, c, int(14 + 16 * grow), 3)

    def update_text(self, u: int, rec: RunRecord) -> list[str]:
        """The HUD lines of update row u: trace and area before -> after, nu, NIS."""
        Pb, Pa = rec.cov[u - 1], rec.cov[u]
        tb, ta = float(np.trace(Pb)), float(np.trace(Pa))
        ab, aa = ellipse_area(Pb[:2, :2], self.c), ellipse_area(Pa[:2, :2], self.c)
        sc = rec.scenario
        j = int(rec.sensor[u])
        offs = np.cumsum([0] + [len(s.measurement_names) for s in sc.sensors])
        names = sc.sensors[j].measurement_names
        nu = rec.nu[u, offs[j] : offs[j + 1]]
        if not np.isfinite(rec.nis[u]):
            return [f"update at k={int(rec.k[u])} skipped (see summary.json)"]
        nu_s = ", ".join(f"{n} {v:+.3f}" for n, v in zip(names, nu.tolist(), strict=True))
        return [
            f"measurement at k={int(rec.k[u])}: trace(P) {tb:.4g} -> {ta:.4g} "
            f"({100 * (ta - tb) / tb:+.1f}%)",
            f"95% area {ab:.4g} -> {aa:.4g} m^2 ({100 * (aa - ab) / ab:+.1f}%)"
            if ab > 0
            else f"95% area {ab:.4g} -> {aa:.4g} m^2",
            f"innovation {nu_s}   NIS {float(rec.nis[u]):.3f}",
        ]

    def _hud(self, surf: pygame.Surface, e: int, state: ViewState) -> None:
        base = self.base
        sc = base.scenario
        f = self.font(TEXT_SIZE)
        lh = f.get_linesize()
        k = int(base.k[e])
        lines = [
            f"{sc.name}  seed {sc.seed}   t = {k * sc.dt:7.3f} s   step {k}/{sc.steps}   "
            f"event: {EVENTS[int(base.event[e])]}   speed {state.speed:g}x"
            f"{'   PAUSED' if state.paused else ''}",
            self.keys_help,
        ]
        u = self.last_update(e)
        cue: list[str] = []
        if u is not None:
            for label, rec in self.records:
                t = self.update_text(u, rec)
                if len(self.records) > 1:
                    t = [f"{label}: {t[0]}", *t[1:]]
                cue += t
        pygame = require_pygame()
        box = pygame.Rect(self.layout.hud)
        pygame.draw.rect(surf, PANEL, box)
        surf.set_clip(box)
        x, y = box.x + PAD, box.y + PAD
        for ln in lines:
            surf.blit(f.render(ln, True, TRUTH), (x, y))
            y += lh
        if self.status_line:
            surf.blit(f.render(state.status, True, MEASURE), (x, y))
            y += lh
        if cue:
            fresh = u == e or (state.play_time - float(self.t_disp[u])) < CUE_SECONDS * 3
            col = MEASURE if fresh else GRID_TEXT
            for ln in cue:
                surf.blit(f.render(ln, True, col), (x, y))
                y += lh
        surf.set_clip(None)

    def _legend_items(self) -> list[tuple[RGB, str, str]]:
        """(colour, text, symbol) of each legend row."""
        items: list[tuple[RGB, str, str]] = [(TRUTH, "ground truth", "fill")]
        for i, (label, _) in enumerate(self.records):
            items.append((SERIES[i % len(SERIES)], f"estimate: {label}", "ring"))
        pct = f"{100 * self.confidence:g}%"
        ell = f"{pct} ellipse" + (f" (axes x{self.exaggerate:g})" if self.exaggerate != 1.0 else "")
        items += [
            (SERIES[0], ell + ", update trail", "line"),
            (PRIOR, "ellipse at each predict", "line"),
            (
                MEASURE,
                "measured landmark, ray from estimate"
                if self.landmarks
                else "measurement: implied position",
                "cross",
            ),
        ]
        if self.landmarks:
            items.append((LANDMARK, "landmark", "star"))
        return items

    def _legend(self, surf: pygame.Surface, state: ViewState) -> None:
        pygame = require_pygame()
        f = self.font(TEXT_SIZE)
        lh = f.get_linesize()
        items = self._legend_items()
        box = pygame.Rect(self.layout.legend)
        pygame.draw.rect(surf, PANEL, box)
        pygame.draw.rect(surf, GRID, box, 1)
        surf.set_clip(box)
        x0, y = box.x + PAD, box.y + PAD
        for col, text, kind in items:
            cx, cy = x0 + 10, y + lh // 2
            if kind == "fill":
                pygame.draw.circle(surf, col, (cx, cy), 6)
            elif kind == "ring":
                pygame.draw.circle(surf, col, (cx, cy), 6, 2)
            elif kind == "line":
                pygame.draw.line(surf, col, (cx - 8, cy), (cx + 8, cy), 2)
            elif kind == "cross":
                pygame.draw.line(surf, col, (cx - 5, cy - 5), (cx + 5, cy + 5), 2)
                pygame.draw.line(surf, col, (cx - 5, cy + 5), (cx + 5, cy - 5), 2)
            else:
                self._star(surf, (cx, cy), 7)
            surf.blit(f.render(text, True, TRUTH), (x0 + 24, y))
            y += lh
        on = " ".join(str(i + 1) if state.layers[n] else "-" for i, n in enumerate(LAYERS))
        surf.blit(f.render(f"layers {on}", True, GRID_TEXT), (x0 + 4, y))
        surf.set_clip(None)

    # ---------------------------------------------------------------- frames as arrays

    def render(self, e: int, state: ViewState | None = None) -> Array:
        """The frame of event ``e`` as an (H, W, 3) uint8 array (headless)."""
        pygame = require_pygame()
        state = state or ViewState(play_time=float(self.t_disp[e]))
        surf = pygame.Surface(self.view.size)
        self.draw(surf, e, state)
        arr: Array = np.ascontiguousarray(pygame.surfarray.array3d(surf).swapaxes(0, 1))
        return arr
