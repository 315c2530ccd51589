"""The panels around the world: the HUD and the legend, and the layout that keeps
them off it (Scene inherits these; they read the scene's records and view)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim.gaussian import ellipse_area
from beliefsim.record.model import EVENTS, UPDATE, RunRecord
from beliefsim.viz.view import (
    CUE_SECONDS,
    GRID,
    GRID_TEXT,
    LANDMARK,
    LAYERS,
    MEASURE,
    PAD,
    PANEL,
    PRIOR,
    RGB,
    SERIES,
    TEXT_SIZE,
    TICK_SIZE,
    TRUTH,
    WRONG,
    Layout,
    View,
    ViewState,
    require_pygame,
)

#: the NEES strip's height (px): drawn only where a legend column has this much room
STRIP_MIN, STRIP_MAX = 110, 200
#: the chi-square band's fill (the figures' band colour on the panel)
BAND = (214, 234, 211)

if TYPE_CHECKING:
    import pygame


class Panels:
    """HUD, legend and layout of a Scene (a mixin: the attributes are the scene's)."""

    records: list[tuple[str, RunRecord]]
    base: RunRecord
    view: View
    layout: Layout
    keys_help: str  # "" in a file (GIF/MP4): keys mean nothing there
    status_line: bool
    confidence: float
    exaggerate: float
    c: float
    landmarks: Sequence[Any]
    t_disp: Any
    tally: dict[str, Any] | None  # an unknown association's running counts

    def font(self, size: int) -> Any:
        raise NotImplementedError

    def last_update(self, e: int) -> int | None:
        raise NotImplementedError

    def _star(self, surf: pygame.Surface, c: tuple[int, int], r: int) -> None:
        raise NotImplementedError

    def hud_lines_max(self) -> int:
        """The most lines the HUD shows: title, keys, [status], three per record at an update."""
        return (1 + int(bool(self.keys_help)) + int(self.status_line) + 3 * len(self.records)
                + int(self.tally is not None))  # fmt: skip

    def _hud_width(self, f: Any) -> int:
        """The widest HUD line the records can produce (a template at the widest numbers)."""
        label = max((lab for lab, _ in self.records), key=len) if len(self.records) > 1 else ""
        sc = self.base.scenario
        src = ""
        if sc.labelled:
            most = max(len(s.landmarks) for s in sc.sensors)
            src = f" (sensor {len(sc.sensors) - 1}, landmark {max(most - 1, 0)})"
        t_max = float(np.nanmax(np.abs(self.base.t))) if len(self.base.t) else 0.0
        widest = [
            f"{sc.name}  seed {sc.seed}   t = {t_max:7.3f} s   step {sc.steps}/"
            f"{sc.steps}   event: predict   speed 500x   PAUSED",
            self.keys_help,
            f"{label + ': ' if label else ''}measurement at k={sc.steps}{src}: trace(P) 0.0000 -> "
            "0.0000 (-00.0%)",
            "95% area 0.0000 -> 0.0000 m^2 (-00.0%)",
            "innovation range +0.000, bearing +0.000   NIS 00.000",
        ]
        if self.tally is not None:
            n = len(self.base.k)
            widest.append(self.tally_line(n - 1) + "  ")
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
        leg_h = lh * (len(items) + int(bool(self.keys_help))) + 2 * PAD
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
        lx, ly, lw, lh_ = best.legend
        below = H - (ly + lh_) - 2 * PAD
        if lx >= best.world[0] + best.world[2] and below >= STRIP_MIN and self._strip_data():
            best = Layout(best.world, best.hud, best.legend,
                          (lx, ly + lh_ + PAD, lw, min(below, STRIP_MAX)))  # fmt: skip
        self.layout = best
        return best

    def _strip_data(self) -> list[tuple[RGB, Any, Any]]:
        """Per record with a NEES: its colour, step-end times and NEES (the strip's data);
        where no record has one (a data run without the whole state's truth), its NIS per
        update instead, when every update has the same number of components."""
        out = []
        for i, (_, rec) in enumerate(self.records):
            ends = rec.step_end()
            nees = rec.nees[ends]
            if np.isfinite(nees).any():
                out.append((SERIES[i % len(SERIES)], rec.t[ends], nees))
        if out or self._strip_nis_dof() is None:
            return out
        for i, (_, rec) in enumerate(self.records):
            up = np.flatnonzero((rec.event == UPDATE) & np.isfinite(rec.nis))
            if len(up) > 1:
                out.append((SERIES[i % len(SERIES)], rec.t[up], rec.nis[up]))
        return out

    def _strip_nis_dof(self) -> int | None:
        """The NIS's one dof over every record's updates (None: none, or several)."""
        m = set()
        for _, rec in self.records:
            used = rec.sensor[(rec.event == UPDATE) & np.isfinite(rec.nis)]
            m |= {len(rec.scenario.sensors[j].measurement_names) for j in set(used.tolist())}
        return m.pop() if len(m) == 1 else None

    def _strip_kind(self) -> tuple[str, int]:
        """What the strip shows: ("NEES", n) or, without a NEES, ("NIS", m)."""
        n = len(self.base.scenario.state_names)
        if any(np.isfinite(rec.nees).any() for _, rec in self.records):
            return "NEES", n
        m = self._strip_nis_dof()
        return ("NIS", m) if m is not None else ("NEES", n)

    def _strip(self, surf: pygame.Surface, e: int) -> None:
        """The NEES of each record up to this event, over the whole run's time axis, on the
        95% band of chi2(n) (one run's NEES per step: inside the band 95% of the time
        when the filter's P matches its errors)."""
        pygame = require_pygame()
        from beliefsim.metrics import chi2_band

        assert self.layout.strip is not None
        box = pygame.Rect(self.layout.strip)
        pygame.draw.rect(surf, PANEL, box)
        pygame.draw.rect(surf, GRID, box, 1)
        f = self.font(TEXT_SIZE)
        kind, dof = self._strip_kind()
        lo, hi = chi2_band(dof, 1, 0.95)
        data = self._strip_data()
        top = max(1.5 * hi, *(float(np.nanpercentile(n, 95)) for _, _, n in data))
        t0 = min(float(t[0]) for _, t, _ in data)
        t1 = max(float(t[-1]) for _, t, _ in data) or 1.0
        title = f"{kind}, band: 95% of chi2({dof})"  # NIS: no NEES without the full truth
        surf.blit(f.render(title, True, TRUTH), (box.x + PAD, box.y + PAD // 2))
        tick = self.font(TICK_SIZE)
        labels = [(v, tick.render(f"{v:.3g}", True, GRID_TEXT)) for v in (top, 0.0, hi)]
        room = max(label.get_width() for _, label in labels) + 4  # the scale, right of the plot
        x0, x1 = box.x + PAD, box.right - PAD - room
        y0, y1 = box.y + PAD + f.get_linesize(), box.bottom - PAD

        def px(t: Any, v: Any) -> Any:
            xs = x0 + (np.asarray(t) - t0) / max(t1 - t0, 1e-12) * (x1 - x0)
            ys = y1 - np.clip(np.asarray(v), 0.0, top) / top * (y1 - y0)
            return np.stack([xs, ys], axis=-1)

        (_, by_hi), (_, by_lo) = px([t0, t0], [hi, lo])
        pygame.draw.rect(surf, BAND, pygame.Rect(x0, int(by_hi), x1 - x0, int(by_lo - by_hi)))
        drawn: list[int] = []
        for v, label in labels:  # the scale: its top, the band's upper edge, zero
            y = int(px([t0], [v])[0][1])
            if any(abs(y - d) < label.get_height() for d in drawn):
                continue  # a band's edge near zero on a tall scale: one label, not two
            drawn.append(y)
            surf.blit(label, (x1 + 4, y - label.get_height() // 2))
        now = float(self.base.t[e])
        for col, t, nees in data:
            ok = np.isfinite(nees) & (t <= now)
            if ok.sum() > 1:
                pygame.draw.lines(surf, col, False, px(t[ok], nees[ok]).tolist(), 1)

    def update_text(self, u: int, rec: RunRecord) -> list[str]:
        """The HUD lines of update row u: trace and area before -> after, nu, NIS."""
        Pb, Pa = rec.cov[u - 1], rec.cov[u]
        tb, ta = float(np.trace(Pb)), float(np.trace(Pa))
        ab, aa = ellipse_area(Pb[:2, :2], self.c), ellipse_area(Pa[:2, :2], self.c)
        sc = rec.scenario
        j = int(rec.sensor[u])
        names = sc.sensors[j].measurement_names
        nu = rec.nu_of(u)
        if not np.isfinite(rec.nis[u]):
            return [f"update at k={int(rec.k[u])} skipped (see summary.json)"]
        nu_s = ", ".join(f"{n} {v:+.3f}" for n, v in zip(names, nu.tolist(), strict=True))
        lm = int(rec.landmark[u])
        true = -1 if rec.true_landmark is None else int(rec.true_landmark[u])
        if rec.true_landmark is not None and lm >= 0:
            # SLAM or an unknown association: the filter's own id, and the truth's (the
            # stars' numbers) where the measurement was of a true landmark
            what = f"map landmark {lm}" + (f" = true {true}" if true >= 0 else ", clutter")
        else:
            what = f"landmark {lm}"
        src = f" (sensor {j}, {what})" if sc.labelled and lm >= 0 else ""
        src = f" (sensor {j})" if sc.labelled and lm < 0 else src
        return [
            f"measurement at k={int(rec.k[u])}{src}: trace(P) {tb:.4g} -> {ta:.4g} "
            f"({100 * (ta - tb) / tb:+.1f}%)",
            f"95% area {ab:.4g} -> {aa:.4g} m^2 ({100 * (aa - ab) / ab:+.1f}%)"
            if ab > 0
            else f"95% area {ab:.4g} -> {aa:.4g} m^2",
            f"innovation {nu_s}   NIS {float(rec.nis[u]):.3f}",
        ]

    def hud_head(self, e: int, state: ViewState) -> list[str]:
        """The HUD's first lines at row e: name, seed, the record's own time (a data run's
        log time), step, event, speed; then the window's keys (none in a file)."""
        base = self.base
        sc = base.scenario
        k = int(base.k[e])
        lines = [
            f"{sc.name}  seed {sc.seed}   t = {float(base.t[e]):7.3f} s   step {k}/{sc.steps}   "
            f"event: {EVENTS[int(base.event[e])]}   speed {state.speed:g}x"
            f"{'   PAUSED' if state.paused else ''}",
        ]
        if self.keys_help:
            lines.append(self.keys_help)
        if self.tally is not None:
            lines.append(self.tally_line(e))
        return lines

    def tally_line(self, e: int) -> str:
        """An unknown association's outcomes up to row e (record/association.py)."""
        assert self.tally is not None
        c = {key: int(v[e]) for key, v in self.tally.items()}
        return (f"paired right {c['correct']}, wrong {c['wrong']}, missed {c['missed']};  "
                f"false reports {c['clutter']}, {c['rejected']} rejected")  # fmt: skip

    def _hud(self, surf: pygame.Surface, e: int, state: ViewState) -> None:
        f = self.font(TEXT_SIZE)
        lh = f.get_linesize()
        lines = self.hud_head(e, state)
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
            slam = any(s.estimate_landmarks for s in self.base.scenario.sensors)
            items.append((LANDMARK, "true landmark (not given)" if slam else "landmark", "star"))
        for i, (label, rec) in enumerate(self.records):
            if rec.slam is not None:
                items.append((SERIES[i % len(SERIES)], f"its map, {pct}: {label}", "cross"))
        if self.tally is not None:
            items.append((WRONG, "paired with the wrong landmark", "cross"))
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
        if self.keys_help:  # the window's layer keys (a file has no keys)
            on = " ".join(str(i + 1) if state.layers[n] else "-" for i, n in enumerate(LAYERS))
            surf.blit(f.render(f"layers {on}", True, GRID_TEXT), (x0 + 4, y))
        surf.set_clip(None)
