"""The pygame window: plays records with the keys of the HUD; resizable.

Keys: space pause, right/left one event forward/back, +/- speed, 1-9 toggle
layers, r restart, s save a PNG screenshot, q or Esc quit. ``keys`` scripts a
session (names as in ``pygame.key.name``, with ``wait:N`` for N frames), which
is how the window is tested under Xvfb and how a demo can run unattended.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from beliefsim.errors import BeliefsimError
from beliefsim.viz.scene import LAYERS, Scene, ViewState, require_pygame


def _screenshot(pygame: object, surf: object, scene: Scene, e: int, out_dir: Path) -> Path:
    import tempfile

    sc = scene.base.scenario
    name = out_dir / f"{sc.name}-seed{sc.seed}-k{int(scene.base.k[e]):05d}-e{e}.png"
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".shot.", suffix=".png", dir=out_dir)
    os.close(fd)
    pygame.image.save(surf, tmp)  # type: ignore[attr-defined]
    os.replace(tmp, name)
    return name


def play(
    scene: Scene,
    state: ViewState | None = None,
    keys: Sequence[str] = (),
    screenshots: str | Path = ".",
    fps: int = 60,
) -> list[Path]:
    """Open the window and play until q/Esc (or the end of ``keys``). Returns screenshots."""
    pygame = require_pygame()
    state = state or ViewState()
    pygame.display.init()
    pygame.font.init()
    try:
        screen = pygame.display.set_mode(scene.view.size, pygame.RESIZABLE)
    except pygame.error as err:
        raise BeliefsimError(
            f"animate: cannot open a window ({err}); use --save FILE.gif to export instead"
        ) from None
    sc = scene.base.scenario
    pygame.display.set_caption(f"beliefsim: {sc.name} seed {sc.seed}")
    clock = pygame.time.Clock()
    shots: list[Path] = []
    aliases = {"plus": "+", "minus": "-", "esc": "escape"}
    script = [aliases.get(k, k) for k in keys]
    for name in script:
        if not name.startswith("wait:"):
            try:
                pygame.key.key_code(name)
            except ValueError:
                raise BeliefsimError(f"--keys: unknown key name {name!r}") from None
    wait = 0
    e = 0
    running = True
    try:
        while running:
            real_dt = clock.tick(fps) / 1000.0
            events = list(pygame.event.get())
            if script and wait == 0:
                name = script.pop(0)
                if name.startswith("wait:"):
                    wait = int(name.split(":", 1)[1])
                else:
                    events.append(pygame.event.Event(pygame.KEYDOWN, key=pygame.key.key_code(name)))
            elif wait:
                wait -= 1
            for ev in events:
                if ev.type == pygame.QUIT:
                    running = False
                elif ev.type == pygame.VIDEORESIZE:
                    screen = pygame.display.set_mode(
                        (max(ev.w, 320), max(ev.h, 240)), pygame.RESIZABLE
                    )
                elif ev.type == pygame.KEYDOWN:
                    key = ev.key
                    if key in (pygame.K_q, pygame.K_ESCAPE):
                        running = False
                    elif key == pygame.K_SPACE:
                        state.paused = not state.paused
                    elif key in (pygame.K_RIGHT, pygame.K_LEFT):
                        state.paused = True
                        e = scene.event_at(state.play_time)
                        e = (
                            min(scene.n_events - 1, e + 1)
                            if key == pygame.K_RIGHT
                            else max(0, e - 1)
                        )
                        state.play_time = float(scene.t_disp[e])
                    elif key in (pygame.K_PLUS, pygame.K_EQUALS, pygame.K_KP_PLUS):
                        state.speed *= 1.5
                    elif key in (pygame.K_MINUS, pygame.K_KP_MINUS):
                        state.speed /= 1.5
                    elif key == pygame.K_r:
                        state.play_time = 0.0
                    elif key == pygame.K_s:
                        shots.append(_screenshot(pygame, screen, scene, e, Path(screenshots)))
                    elif pygame.K_1 <= key <= pygame.K_9:
                        name_l = LAYERS[key - pygame.K_1]
                        state.layers[name_l] = not state.layers[name_l]
            if not running:
                break
            if not state.paused:
                state.play_time = min(scene.duration, state.play_time + real_dt * state.speed)
            e = scene.event_at(state.play_time)
            scene.draw(screen, e, state)
            pygame.display.flip()
            if not script and wait == 0 and keys:
                running = False  # a scripted session ends with its script
    finally:
        pygame.display.quit()
    return shots
