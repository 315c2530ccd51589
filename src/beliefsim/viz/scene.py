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

from beliefsim.analysis.metrics import ellipse_scale
from beliefsim.errors import BeliefsimError
from beliefsim.gaussian import ellipse_area
from beliefsim.record.model import EVENTS, UPDATE, RunRecord
from beliefsim.viz.geometry import ellipse_points, measurement_points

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
GRID_TEXT: RGB = (120, 120, 120)
TRUTH: RGB = (34, 34, 34)
MEASURE: RGB = (214, 39, 40)
PRIOR: RGB = (255, 127, 14)
LANDMARK: RGB = (230, 180, 0)
SERIES: tuple[RGB, ...] = (
    (31, 119, 180),
    (148, 103, 189),
    (44, 160, 44),
    (140, 86, 75),
    (227, 119, 194),
    (23, 190, 207),
)

#: Simulated seconds per real second by default: q1 (100 s) plays in about 20 s.
DEFAULT_SPEED = 5.0
#: How long (display seconds of simulated time) a measurement's cue stays on screen.
CUE_SECONDS = 0.6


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


@dataclass
class View:
    """World (m, y up) to screen (px, y down): fitted to bounds with margins."""

    bounds: tuple[float, float, float, float]  # xmin, xmax, ymin, ymax
    size: tuple[int, int]
    margin: int = 56
    scale: float = field(init=False)
    ox: float = field(init=False)
    oy: float = field(init=False)

    def __post_init__(self) -> None:
        self.fit(self.size)

    def fit(self, size: tuple[int, int]) -> None:
        self.size = size
        xmin, xmax, ymin, ymax = self.bounds
        w, h = max(size[0] - 2 * self.margin, 50), max(size[1] - 2 * self.margin, 50)
        self.scale = min(w / max(xmax - xmin, 1e-9), h / max(ymax - ymin, 1e-9))
        cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
        self.ox = size[0] / 2 - self.scale * cx
        self.oy = size[1] / 2 + self.scale * cy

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


class Scene:
    """Everything needed to draw any frame of one or several records over one truth."""

    def __init__(
        self,
        records: Sequence[tuple[str, RunRecord]],
        confidence: float = 0.95,
        exaggerate: float = 1.0,
        size: tuple[int, int] = (1000, 760),
        particles: Sequence[Any] | None = None,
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
        self.view = View((lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad), size)
        self._fonts: dict[int, Any] = {}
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
            self._fonts[size] = pygame.font.Font(None, size)
        return self._fonts[size]

    def draw(self, surf: pygame.Surface, e: int, state: ViewState) -> None:
        """Draw the frame of event row ``e`` (at playback time state.play_time) on ``surf``."""
        pygame = require_pygame()
        if surf.get_size() != self.view.size:
            self.view.fit(surf.get_size())
        L = state.layers
        surf.fill(BG)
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
        if L["hud"]:
            self._hud(surf, e, state)
        if L["legend"]:
            self._legend(surf, state)

    def _grid(self, surf: pygame.Surface) -> None:
        pygame = require_pygame()
        W, H = surf.get_size()
        v = self.view
        x0, y1 = v.world(0, 0)
        x1, y0 = v.world(W, H)
        step = nice_step(max(x1 - x0, y1 - y0), 10)
        f = self.font(15)
        x = math.floor(x0 / step) * step
        while x <= x1:
            px, _ = v.px(x, 0.0)
            pygame.draw.line(surf, GRID, (px, 0), (px, H), 1)
            surf.blit(f.render(f"{x:g}", True, GRID_TEXT), (px + 2, H - 16))
            x += step
        y = math.floor(y0 / step) * step
        while y <= y1:
            _, py = v.px(0.0, y)
            pygame.draw.line(surf, GRID, (0, py), (W, py), 1)
            surf.blit(f.render(f"{y:g}", True, GRID_TEXT), (3, py - 14))
            y += step
        # scale bar, bottom left, a 1-2-5 length of about 1/6 of the width
        bar = nice_step((x1 - x0) / 6.0, 1)
        blen = int(bar * v.scale)
        bx, by = 24, H - 34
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
        f = self.font(20)
        k = int(base.k[e])
        lines = [
            f"{sc.name}  seed {sc.seed}   t = {k * sc.dt:7.3f} s   step {k}/{sc.steps}   "
            f"event: {EVENTS[int(base.event[e])]}",
            f"speed {state.speed:g}x{'   PAUSED' if state.paused else ''}   "
            "[space] pause  [<-/->] event  [+/-] speed  [1-9] layers  [r] restart  "
            "[s] save  [q] quit",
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
        n_lines = len(lines) + len(cue)
        width = max(f.size(ln)[0] for ln in lines + cue) + 16
        panel = pygame.Surface((width, 20 * n_lines + 12), pygame.SRCALPHA)
        panel.fill((*BG, 225))
        surf.blit(panel, (2, 2))
        y = 8
        for ln in lines:
            surf.blit(f.render(ln, True, TRUTH), (10, y))
            y += 20
        if cue:
            fresh = u == e or (state.play_time - float(self.t_disp[u])) < CUE_SECONDS * 3
            col = MEASURE if fresh else GRID_TEXT
            for ln in cue:
                surf.blit(f.render(ln, True, col), (10, y))
                y += 19

    def _legend(self, surf: pygame.Surface, state: ViewState) -> None:
        pygame = require_pygame()
        f = self.font(18)
        items: list[tuple[RGB, str, str]] = [(TRUTH, "ground truth", "fill")]
        for i, (label, _) in enumerate(self.records):
            items.append((SERIES[i % len(SERIES)], f"estimate: {label}", "ring"))
        pct = f"{100 * self.confidence:g}%"
        ell = f"{pct} ellipse" + (f" (axes x{self.exaggerate:g})" if self.exaggerate != 1.0 else "")
        items += [
            (SERIES[0], ell + ", update trail", "line"),
            (PRIOR, "ellipse trail at each predict", "line"),
            (
                MEASURE,
                "measurement"
                + (
                    ": landmark as measured, ray from the estimate"
                    if self.landmarks
                    else ": implied position"
                ),
                "cross",
            ),
        ]
        if self.landmarks:
            items.append((LANDMARK, "landmark", "star"))
        W = surf.get_size()[0]
        w = 20 + max(f.size(t)[0] for _, t, _ in items) + 30
        x0, y = W - w - 10, 50
        box = pygame.Rect(x0 - 6, y - 6, w + 6, 20 * len(items) + 36)
        panel = pygame.Surface(box.size, pygame.SRCALPHA)
        panel.fill((*BG, 215))
        surf.blit(panel, box.topleft)
        pygame.draw.rect(surf, GRID, box, 1)
        for col, text, kind in items:
            cx, cy = x0 + 10, y + 8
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
            y += 20
        on = " ".join(str(i + 1) if state.layers[n] else "-" for i, n in enumerate(LAYERS))
        surf.blit(f.render(f"layers {on}", True, GRID_TEXT), (x0 + 4, y + 4))

    # ---------------------------------------------------------------- frames as arrays

    def render(self, e: int, state: ViewState | None = None) -> Array:
        """The frame of event ``e`` as an (H, W, 3) uint8 array (headless)."""
        pygame = require_pygame()
        state = state or ViewState(play_time=float(self.t_disp[e]))
        surf = pygame.Surface(self.view.size)
        self.draw(surf, e, state)
        arr: Array = np.ascontiguousarray(pygame.surfarray.array3d(surf).swapaxes(0, 1))
        return arr
