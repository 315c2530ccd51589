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
from typing import Any

from beliefsim.errors import BeliefsimError
from beliefsim.record.outputs import fresh_path
from beliefsim.viz.scene import Scene
from beliefsim.viz.view import LAYERS, ViewState, require_pygame


def _screenshot(pygame: object, surf: object, scene: Scene, e: int, out_dir: Path) -> Path:
    import tempfile

    sc = scene.base.scenario
    out_dir.mkdir(parents=True, exist_ok=True)
    # a new name each time: a screenshot never replaces a file
    name = fresh_path(out_dir / f"{sc.name}-seed{sc.seed}-k{int(scene.base.k[e]):05d}-e{e}.png")
    fd, tmp = tempfile.mkstemp(prefix=".shot.", suffix=".png", dir=out_dir)
    os.close(fd)
    pygame.image.save(surf, tmp)  # type: ignore[attr-defined]
    os.replace(tmp, name)
    return name


_KEY_ALIASES = {"plus": "+", "minus": "-", "esc": "escape"}


class KeyScript:
    """A scripted session (``--keys``): key names as in ``pygame.key.name`` (and the
    aliases plus, minus, esc), ``wait`` for one frame, ``wait:N`` for N frames.

    Names are checked up front (a one-line error names the bad one); each frame
    ``events()`` gives the key presses due then.
    """

    def __init__(self, pygame: Any, keys: Sequence[str]) -> None:
        self.pygame = pygame
        self.items = [_KEY_ALIASES.get(k, k) for k in keys]
        self.active = bool(self.items)
        self._wait = 0
        for name in self.items:
            if name == "wait" or name.startswith("wait:"):
                continue
            try:
                pygame.key.key_code(name)
            except ValueError:
                raise BeliefsimError(f"--keys: unknown key name {name!r}") from None

    @property
    def done(self) -> bool:
        """True once a scripted session has played all of its script."""
        return self.active and not self.items and self._wait == 0

    def events(self) -> list[Any]:
        if self._wait:
            self._wait -= 1
            return []
        if not self.items:
            return []
        name = self.items.pop(0)
        if name == "wait":
            return []
        if name.startswith("wait:"):
            self._wait = int(name.split(":", 1)[1])
            return []
        code = self.pygame.key.key_code(name)
        return [self.pygame.event.Event(self.pygame.KEYDOWN, key=code)]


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
    script = KeyScript(pygame, keys)
    e = 0
    running = True
    try:
        while running:
            real_dt = clock.tick(fps) / 1000.0
            events = list(pygame.event.get()) + script.events()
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
            if script.done:
                running = False  # a scripted session ends with its script
    finally:
        pygame.display.quit()
    return shots
