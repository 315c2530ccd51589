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
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim.analysis.geometry import ellipse_points, measurement_points
from beliefsim.errors import BeliefsimError
from beliefsim.metrics import ellipse_scale
from beliefsim.record.model import UPDATE, RunRecord
from beliefsim.viz.panels import Panels
from beliefsim.viz.view import (
    BG,
    CUE_SECONDS,
    GRID,
    GRID_TEXT,
    LANDMARK,
    MEASURE,
    PRIOR,
    RGB,
    SERIES,
    TICK_SIZE,
    TRUTH,
    WINDOW_KEYS,
    WRONG,
    Array,
    View,
    ViewState,
    _font_path,
    _mix,
    nice_step,
    require_pygame,
)

if TYPE_CHECKING:
    import pygame


class Scene(Panels):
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
        interactive: bool = True,
    ) -> None:
        """``interactive`` False: frames for a file (GIF/MP4), without the window's keys
        and layer numbers, which mean nothing there."""
        if not records:
            raise BeliefsimError("animate: expected at least one record")
        base = records[0][1]
        for label, rec in records[1:]:
            if rec.k.shape != base.k.shape or not np.array_equal(
                rec.truth, base.truth, equal_nan=True
            ):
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
        self.heading = sc.pose
        # display time: an update half a step after its predict (a data run: its own time)
        self.t_disp = (
            base.t - base.t[0]
            if sc.data is not None
            else base.k * sc.dt + np.where(base.event == UPDATE, 0.5 * sc.dt, 0.0)
        )
        self.duration = float(self.t_disp[-1])
        self.ends = base.step_end()
        self.meas = {m.row: (m.point, m.origin) for m in measurement_points(base)}
        self.updates = np.flatnonzero(base.event == UPDATE)
        self.landmarks = [p for s in sc.sensors for p in s.landmarks]
        #: each landmark's index in its sensor's list (the record's `landmark` column)
        self.landmark_ids = [j for s in sc.sensors for j in range(len(s.landmarks))]
        # each update row's landmark as an index into self.landmarks (-1: none)
        first = np.cumsum([0] + [len(s.landmarks) for s in sc.sensors])
        used = base.landmark
        if base.slam is not None and base.slam.stands_for is not None:  # the filter's ids
            stands = np.append(base.slam.stands_for, -1)  # -> the truth's (-1: none)
            used = np.where(used >= 0, stands[np.minimum(used, len(stands) - 1)], -1)
        self.used = np.where(used >= 0, first[np.maximum(base.sensor, 0)] + used, -1)
        #: an unknown association: the running counts of its outcomes (the HUD's line)
        self.tally: dict[str, Any] | None = None
        if base.true_landmark is not None and any(s.association != "known" for s in sc.sensors):
            from beliefsim.record.association import association_rows

            rows = association_rows(base)
            rows["rejected"] = rows["clutter"] & (base.landmark < 0)
            self.tally = {key: np.cumsum(v) for key, v in rows.items()}
            self.wrong = rows["wrong"]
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
        self.keys_help = keys_help if interactive else ""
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
        r_star = 11 if len(self.landmarks) < 20 else 7
        for M in self.landmarks:
            self._star(surf, self.view.px(float(M[0]), float(M[1])), r_star)
        if L["measurements"]:
            self._used_landmarks(surf, e, r_star)
        if L["measurements"]:
            self._measurements(surf, e)
        for i, (_, rec) in enumerate(self.records):
            if rec.slam is not None and L["ellipse"]:
                self._estimated_map(surf, rec, k, SERIES[i % len(SERIES)])
        if len(self.landmarks) > 1:  # numbered as the HUD and the record name them
            self._landmark_numbers(surf, r_star)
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
            if L["estimate"]:  # each estimate's ring again, over the truth's dot: both show
                for i, (_, rec) in enumerate(self.records):
                    self._robot(surf, rec.mean[e], SERIES[i % len(SERIES)], hollow=True)
        self._cue(surf, e, state)
        surf.set_clip(None)
        if L["hud"]:
            self._hud(surf, e, state)
        if L["legend"]:
            self._legend(surf, state)
            if self.layout.strip is not None:
                self._strip(surf, e)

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
            label = f.render(f"{x:g}", True, GRID_TEXT)
            if ax <= px and px + 3 + label.get_width() <= ax + aw:  # whole, or not at all
                surf.blit(label, (px + 3, ay + ah - th - 1))
            x += step
        y = math.floor(y0 / step) * step
        while y <= y1:
            _, py = v.px(0.0, y)
            pygame.draw.line(surf, GRID, (ax, py), (ax + aw, py), 1)
            if ay + th <= py <= ay + ah - 2 * th:  # whole, and clear of the x labels' row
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

    def _landmark_numbers(self, surf: pygame.Surface, r: int) -> None:
        """Each true landmark's number at its star's upper right, drawn over the map's
        ellipses (a backing would hide the ellipses' ends instead)."""
        tag = self.font(TICK_SIZE)
        for M, j in zip(self.landmarks, self.landmark_ids, strict=True):
            cx, cy = self.view.px(float(M[0]), float(M[1]))
            surf.blit(tag.render(str(j), True, TRUTH), (cx + r, cy - r - 4))

    def _estimated_map(self, surf: pygame.Surface, rec: RunRecord, k: int, col: RGB) -> None:
        """A SLAM record's landmarks as the filter has them after step k's reports: a cross
        and a 95% ellipse each (landmarks not placed yet are not drawn)."""
        pygame = require_pygame()
        mp = rec.slam
        assert mp is not None
        t = int(np.searchsorted(mp.trace_k, k, side="right")) - 1
        if t < 0:
            return
        for j in np.flatnonzero(np.isfinite(mp.trace_mean[t, :, 0])).tolist():
            M, P = mp.trace_mean[t, j], mp.trace_cov[t, j]
            pts = ellipse_points(M, P, self.confidence, self.exaggerate, n=48)
            pygame.draw.lines(surf, col, True, self.view.pts(pts), 2)
            cx, cy = self.view.px(float(M[0]), float(M[1]))
            pygame.draw.line(surf, col, (cx - 5, cy - 5), (cx + 5, cy + 5), 2)
            pygame.draw.line(surf, col, (cx - 5, cy + 5), (cx + 5, cy - 5), 2)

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

    def _used_landmarks(self, surf: pygame.Surface, e: int, r: int) -> None:
        """A ring around each landmark the latest step's updates (up to row e) used."""
        pygame = require_pygame()
        shown = self.updates[self.updates <= e]
        if not len(shown) or not self.landmarks:
            return
        k = int(self.base.k[shown[-1]])
        for u in shown[self.base.k[shown] == k].tolist():
            i = int(self.used[u])
            if i >= 0:
                M = self.landmarks[i]
                pygame.draw.circle(surf, MEASURE, self.view.px(float(M[0]), float(M[1])), r + 5, 2)

    def _measurements(self, surf: pygame.Surface, e: int) -> None:
        pygame = require_pygame()
        shown = [u for u in self.updates[self.updates <= e].tolist() if u in self.meas]
        for n, u in enumerate(shown[::-1]):
            p, origin = self.meas[u]
            a = max(0.18, 1.0 - 0.12 * n)
            col = _mix(WRONG if self.tally is not None and self.wrong[u] else MEASURE, BG, a)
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
        if u == e and u in self.meas and (state.paused or age < CUE_SECONDS):
            p, _ = self.meas[u]
            c = self.view.px(float(p[0]), float(p[1]))
            grow = 0.0 if state.paused else min(1.0, max(0.0, age / CUE_SECONDS))
            pygame.draw.circle(surf, MEASURE, c, int(14 + 16 * grow), 3)

    # ---------------------------------------------------------------- frames as arrays

    def render(self, e: int, state: ViewState | None = None) -> Array:
        """The frame of event ``e`` as an (H, W, 3) uint8 array (headless)."""
        pygame = require_pygame()
        state = state or ViewState(play_time=float(self.t_disp[e]))
        surf = pygame.Surface(self.view.size)
        self.draw(surf, e, state)
        arr: Array = np.ascontiguousarray(pygame.surfarray.array3d(surf).swapaxes(0, 1))
        return arr
