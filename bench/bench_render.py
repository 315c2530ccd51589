"""Headless rendering and GIF encoding of the animation (issue 3's figures).

Renders every event frame of a q2b record (1006 steps, trails on) at 800x600
with SDL's dummy driver and reports frames per second; then encodes the whole
q1 animation to GIF and reports the encoding time against the rendering time of
the same frames, measured in this run.
"""

from __future__ import annotations

import os
import tempfile
import time

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from beliefsim.record.reader import load_run
from beliefsim.record.writer import write_run
from beliefsim.scenarios import load
from beliefsim.sim import run
from beliefsim.viz.export import export
from beliefsim.viz.scene import Scene
from beliefsim.viz.view import ViewState, require_pygame


def main() -> None:
    pygame = require_pygame()
    with tempfile.TemporaryDirectory() as d:
        for name in ("q2b", "q1"):
            write_run(run(load(name, seed=7)), os.path.join(d, name))
        rec = load_run(os.path.join(d, "q2b"))
        scene = Scene([("ekf", rec)], size=(800, 600))
        surf = pygame.Surface((800, 600))
        state = ViewState()
        n = scene.n_events
        t0 = time.perf_counter()
        for e in range(n):
            state.play_time = float(scene.t_disp[e])
            scene.draw(surf, e, state)
        dt = time.perf_counter() - t0
        print(f"q2b: {n} frames at 800x600 in {dt:.2f} s: {n / dt:6.1f} frames/s (target >= 200)")
        rec1 = load_run(os.path.join(d, "q1"))
        scene1 = Scene([("kf", rec1)], size=(800, 600))
        times = scene1.frame_times(15.0, 5.0)
        t0 = time.perf_counter()
        for t in times.tolist():
            state.play_time = t
            scene1.draw(surf, scene1.event_at(t), state)
            pygame.surfarray.array3d(surf)
        render = time.perf_counter() - t0
        t0 = time.perf_counter()
        export(scene1, os.path.join(d, "q1.gif"), fps=15.0, speed=5.0, quiet=True)
        total = time.perf_counter() - t0
        print(f"q1: GIF of {len(times)} frames: rendering {render:.2f} s, export {total:.2f} s "
              f"-> {total / render:4.2f}x the rendering (target <= 2x)")  # fmt: skip


if __name__ == "__main__":
    main()
