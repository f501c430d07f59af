"""A recorded run in MuJoCo's interactive viewer (``mujoco.viewer.launch_passive``), replayed from its trace.

The viewer shows the run's model with the overlays of the videos (:func:`redqp.render.scene.add_overlays`,
drawn into the viewer's user scene); the replay clock advances ``speed`` simulated seconds per
wall-clock second while playing. Keys (:data:`KEYS`): space plays or pauses, → and ← step
:data:`STEP_S` forward or back (pausing), Home goes back to the start.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from redqp.render.replay import Replay
from redqp.render.scene import Overlay, add_overlays, scene_option

#: Seconds of the run one arrow key moves the replay by.
STEP_S = 1.0
#: GLFW key codes the viewer's key callback receives.
KEY_SPACE, KEY_RIGHT, KEY_LEFT, KEY_HOME = 32, 262, 263, 268
KEYS = {KEY_SPACE: "play / pause", KEY_RIGHT: f"+{STEP_S:g} s", KEY_LEFT: f"−{STEP_S:g} s", KEY_HOME: "start"}


@dataclass
class Clock:
    """The replay's time [s] within [start, end], advanced while playing and moved by the keys."""

    start: float
    end: float
    time: float
    playing: bool = True

    def key(self, keycode: int) -> None:
        """Apply one key press (:data:`KEYS`); other keys do nothing."""
        if keycode == KEY_SPACE:
            self.playing = not self.playing
            if self.playing and self.time >= self.end:
                self.time = self.start
        elif keycode in (KEY_RIGHT, KEY_LEFT):
            self.playing = False
            step = STEP_S if keycode == KEY_RIGHT else -STEP_S
            self.time = min(max(self.time + step, self.start), self.end)
        elif keycode == KEY_HOME:
            self.time = self.start

    def advance(self, seconds: float) -> None:
        """Move ``seconds`` of simulated time on while playing; stop at the end."""
        if self.playing:
            self.time = min(self.time + seconds, self.end)
            self.playing = self.time < self.end


def view(replay: Replay, speed: float = 1.0) -> None:
    """Open the viewer on ``replay`` and replay it until the window is closed (needs a display)."""
    import mujoco.viewer

    model = replay.robot.mj_model
    data = mujoco.MjData(model)
    clock = Clock(replay.start, replay.end, replay.start)
    sizes = Overlay.of(float(model.stat.extent), 480)
    with mujoco.viewer.launch_passive(model, data, key_callback=clock.key) as handle:
        option = scene_option(model)
        handle.opt.geomgroup[:] = option.geomgroup
        last = time.perf_counter()
        while handle.is_running():
            now = time.perf_counter()
            clock.advance(speed * (now - last))
            last = now
            with handle.lock():
                replay.pose(data, clock.time)
                handle.user_scn.ngeom = 0
                add_overlays(handle.user_scn, replay, data, clock.time, sizes)
            handle.sync()
            time.sleep(1 / 60)


__all__ = ["KEYS", "STEP_S", "Clock", "view"]
