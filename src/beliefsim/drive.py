"""`beliefsim drive`: steer the robot with the keyboard; truth and filter run live.

Up/Down: both wheels faster/slower; Left/Right: turn (one wheel faster, the
other slower); space: hold the scenario's controls again; Esc or q: end. The
truth and the filter advance at the scenario's rate (one step every T seconds
of real time, times --speed) and the view draws from the growing record; when
the session ends it is saved as an ordinary run record (replay, plot, report).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from beliefsim.errors import BeliefsimError
from beliefsim.record.model import RunRecord
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.live import LiveSession
from beliefsim.viz.scene import Scene
from beliefsim.viz.view import ViewState, require_pygame
from beliefsim.viz.window import KeyScript

#: Wheel-rate change per key press (rad/s).
STEP_RATE = 0.5

#: The keys drive answers, as its HUD lists them (the arrows steer here).
DRIVE_KEYS = (
    "[\u2191/\u2193] faster/slower  [\u2190/\u2192] turn  [space] scenario's controls  "
    "[Esc] end and save"
)


def drive(
    scenario: Scenario,
    speed: float = 1.0,
    size: tuple[int, int] = (1000, 760),
    keys: Sequence[str] = (),
    max_steps: int | None = None,
) -> RunRecord:
    """Run a live session in a window and return its record.

    With scripted ``keys`` (tests, demos) the session advances exactly one step
    per frame, so it is deterministic; otherwise one step per T / speed seconds.
    """
    pygame = require_pygame()
    session = LiveSession(scenario)
    u = [float(v) for v in scenario.control]
    steered = len(u) == 2  # the arrows steer two wheel rates; other models are watched
    limit = max_steps if max_steps is not None else scenario.steps
    pygame.display.init()
    pygame.font.init()
    try:
        screen = pygame.display.set_mode(size, pygame.RESIZABLE)
    except pygame.error as err:
        raise BeliefsimError(f"drive: cannot open a window ({err})") from None
    pygame.display.set_caption(f"beliefsim drive: {scenario.name} (arrows steer, Esc ends)")
    clock = pygame.time.Clock()
    script = KeyScript(pygame, keys)
    scripted = script.active
    owed = 0.0
    state = ViewState(speed=speed)
    running = True
    try:
        while running and session.k < limit:
            real_dt = clock.tick(60) / 1000.0
            if script.done:
                break  # a scripted session ends with its script
            events = list(pygame.event.get()) + script.events()
            for ev in events:
                if ev.type == pygame.QUIT:
                    running = False
                elif ev.type == pygame.VIDEORESIZE:
                    screen = pygame.display.set_mode(
                        (max(ev.w, 320), max(ev.h, 240)), pygame.RESIZABLE
                    )
                elif ev.type == pygame.KEYDOWN:
                    if ev.key in (pygame.K_ESCAPE, pygame.K_q):
                        running = False
                    elif not steered:
                        continue
                    elif ev.key == pygame.K_UP:
                        u = [u[0] + STEP_RATE, u[1] + STEP_RATE]
                    elif ev.key == pygame.K_DOWN:
                        u = [u[0] - STEP_RATE, u[1] - STEP_RATE]
                    elif ev.key == pygame.K_LEFT:
                        u = [u[0] + STEP_RATE / 2, u[1] - STEP_RATE / 2]
                    elif ev.key == pygame.K_RIGHT:
                        u = [u[0] - STEP_RATE / 2, u[1] + STEP_RATE / 2]
                    elif ev.key == pygame.K_SPACE:
                        u = [float(v) for v in scenario.control]
            if not running:
                break
            n_steps = 1 if scripted else 0
            if not scripted:
                owed += real_dt * speed / scenario.dt
                n_steps = int(owed)
                owed -= n_steps
            for _ in range(min(n_steps, limit - session.k)):
                session.step(*u)
            if session.k == 0:
                continue
            rec = session.record()
            scene = Scene(
                [("live " + scenario.filter.type, rec)],
                size=screen.get_size(),
                keys_help=DRIVE_KEYS,
                status_line=True,
            )
            e = scene.n_events - 1
            state.play_time = float(scene.t_disp[e])
            state.status = (
                f"wheels u_r {u[0]:.2f}  u_l {u[1]:.2f} rad/s"
                if steered
                else "inputs " + " ".join(f"{n} {v:.3g}" for n, v in zip(
                    scenario.motion.inputs, u, strict=True)) if u else "no inputs: watch it run"
            )  # fmt: skip
            scene.draw(screen, e, state)
            pygame.display.flip()
    finally:
        pygame.display.quit()
    return session.record()


def save(record: RunRecord, out: str | Path) -> Path:
    from beliefsim.record.writer import write_run

    return write_run(record, out)
