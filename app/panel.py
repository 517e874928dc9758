"""The control panel: viser widgets bound to the :class:`~app.session.Session`.

Callbacks run on viser's thread pool. They only hand a change to the session (which validates
it with the library and applies it between control periods) and show the library's message
when it is refused. :meth:`Panel.sync` (called by the app's frame loop) brings every widget
back to the session's configuration, so every tab shows the same settings; a widget set from
Python fires its callback, which sees an unchanged value and does nothing.

The fields are in :mod:`app.fields`, the status table and plots in :mod:`app.plots`. The
module is past 500 lines because one class binds every widget of the page: its sections
(messages, run, presets, path, compare, sync) share the panel's state and the rule that a
widget set from the session never writes back.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser
import viser.uplot

from pepper_mpc.config import Config
from pepper_mpc.errors import ConfigError, PepperMPCError

from .fields import ADVANCED, CONTROLLER, WEIGHTS, Field, log_marks
from .page import FOLLOW_LABEL
from .plots import Plots, status_markdown
from .presets import SHIPPED_SUFFIX, PresetExistsError, PresetStore, validate_name
from .security import escape_markdown, send_download
from .session import DRAW_AREA, Session, draw_refusal, ground_point, scenario_names
from .view import Snapshot

#: Widgets with more waypoints than this get no drag gizmos (one gizmo per waypoint).
MAX_GIZMOS = 40
#: Plot refresh period (s).
PLOT_PERIOD = 0.2
#: How long a message stays when nothing replaces or clears it (s): a success, a refusal.
MESSAGE_SECONDS = (8.0, 30.0)
#: Width of the message window (px).
MESSAGE_WIDTH = 380
#: Shown under the draw-mode box while it is ticked.
DRAW_HINT = (
    "**Drawing:** the first click on the floor starts a new path from the robot's reference "
    "point (tick *extend* to add to the current path instead); each click adds a waypoint. "
    "Area: x {:g} to {:g} m, y {:g} to {:g} m (the floor grid)."
).format(*DRAW_AREA)


#: Set while Panel code sets widgets from the session (their callbacks must not echo back).
_SYNC = threading.local()


@dataclass(frozen=True)
class Message:
    """The one message the page shows: what was done or refused, and about what.

    ``key`` names what it is about (a configuration key such as ``controller.horizon``,
    ``preset``, ``upload``, ``draw``, ``loop``, ``fall``); ``since`` is ``time.monotonic()``.
    """

    text: str
    error: bool
    key: str
    since: float

    def markdown(self) -> str:
        return ("**Error:** " if self.error else "") + escape_markdown(self.text)


class _Bound:
    """Widgets of a list of fields, for the main lane or the ghost lane."""

    def __init__(self, panel: Panel, gui: Any, fields: list[Field], ghost: bool) -> None:
        self.panel = panel
        self.fields = fields
        self.ghost = ghost
        self.handles: dict[tuple[str, str], Any] = {}
        for f in fields:
            self.handles[(f.section, f.key)] = self._make(gui, f)

    def _make(self, gui: Any, f: Field) -> Any:
        config = self._config() or self.panel.session.desired_config()
        value = f.to_widget(getattr(getattr(config, f.section), f.key))
        hint = f.hint or None
        if f.kind == "dropdown":
            handle = gui.add_dropdown(f.label, tuple(f.options), initial_value=value, hint=hint)
        elif f.kind == "int":
            handle = gui.add_slider(
                f.label,
                int(f.lo),
                int(f.hi),
                int(f.step),
                int(min(f.hi, max(f.lo, value))),
                hint=hint,
            )
        elif f.kind == "log":
            handle = gui.add_slider(
                f.label,
                f.lo,
                f.hi,
                f.step,
                value,
                hint=hint,
                marks=log_marks(int(f.lo), int(f.hi), max(2, math.ceil((f.hi - f.lo) / 3))),
            )
        else:
            handle = gui.add_slider(
                f.label, f.lo, f.hi, f.step, float(min(f.hi, max(f.lo, value))), hint=hint
            )

        @handle.on_update
        def _(event: Any, f: Field = f, handle: Any = handle) -> None:
            self._changed(event, f, handle)

        return handle

    def _config(self) -> Config | None:
        if self.ghost:
            return self.panel.session.desired_ghost()[0]
        return self.panel.session.desired_config()

    def _changed(self, event: Any, f: Field, handle: Any) -> None:
        if getattr(_SYNC, "active", False):
            return  # fired by sync() itself (same thread): the session is the source
        config = self._config()
        if config is None:
            return
        value = f.from_widget(handle.value)
        if f.same(value, getattr(getattr(config, f.section), f.key)):
            return  # set from Python (sync) or unchanged
        try:
            self.panel.session.update_config({f.section: {f.key: value}}, ghost=self.ghost)
        except PepperMPCError as exc:
            self.panel.say(str(exc), error=True, key=f"{f.section}.{f.key}")
            self.sync(self._config())
            return
        self.panel.accepted()

    def sync(self, config: Config | None) -> None:
        """Show ``config``. A value outside a slider's range shows at the slider's end and
        is left as it is in the configuration (the callbacks this fires are ignored)."""
        if config is None:
            return
        _SYNC.active = True
        try:
            for f in self.fields:
                handle = self.handles[(f.section, f.key)]
                want = f.to_widget(getattr(getattr(config, f.section), f.key))
                if f.kind in ("slider", "int", "log"):
                    want = min(f.hi, max(f.lo, want))
                if not f.same(f.from_widget(handle.value), f.from_widget(want)):
                    handle.value = want
        finally:
            _SYNC.active = False


class Panel:
    """Every widget of the page, bound to ``session``; presets from ``store``."""

    def __init__(
        self,
        server: viser.ViserServer,
        session: Session,
        store: PresetStore,
        see_through: Callable[[bool], None] | None = None,
    ) -> None:
        self.server = server
        self.session = session
        self.store = store
        gui = server.gui
        gui.configure_theme(
            control_width="medium", show_share_button=False, brand_color=(40, 110, 220)
        )
        # The main panel docked right and the plots docked left: the 3D view is the space
        # between them (not under a floating panel), and each dock folds to a rail.
        gui.main_panel.dock_right()
        gui.add_markdown("**Pepper MPC** · Lafaye, Gouaillier, Wieber (Humanoids 2014)")
        # The one place for messages (what was done, what was refused and why): a small
        # window over the 3D view's bottom-left corner, shown while there is a message, so
        # that it is in sight whichever folder the panel is scrolled to.
        self.message_panel = gui.add_panel(visible=False)
        with self.message_panel.add_tab("Message", viser.Icon.MESSAGE):
            self.message = gui.add_markdown("")
        self.message_panel.float(x=15, y=-15, width=MESSAGE_WIDTH)
        self._message: Message | None = None
        self._message_lock = threading.Lock()
        self._loop_message = ""
        self.status = gui.add_markdown("starting...")
        self._last_status = ""
        self._status_seq: tuple = ()
        self._config_seen: Config | None = None
        self._ghost_seen: Config | None = None
        self._last_plot = 0.0
        self._path_seen: Any = None
        self._gizmos: list[Any] = []
        self._gizmo_lock = threading.Lock()  # the frame loop and callbacks both rebuild them
        self._draw_callback: Any = None
        self._fallen = False

        with gui.add_folder("Run"):
            playing = session.playing
            self.play = gui.add_button(
                "Pause" if playing else "Play",
                icon=viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY,
            )
            self.play.on_click(self._toggle_play)
            row = gui.add_button_group("Period", ("Step", "Reset"))
            row.on_click(self._run_button)
            self.sim_speed = gui.add_slider(
                "sim speed (log2)",
                -3.0,
                2.0,
                0.25,
                0.0,
                marks=((-3, "1/8x"), (-2, "1/4x"), (-1, "1/2x"), (0, "1x"), (1, "2x"), (2, "4x")),
                hint="simulated seconds per wall second, log2",
            )
            self.sim_speed.on_update(self._speed_changed)
            self.speed = gui.add_slider(
                "reference speed (m/s)",
                0.0,
                1.4,
                0.05,
                self._path_speed(),
                hint="speed of the reference point",
            )
            self.speed.on_update(self._ref_speed_changed)
            self.scenario = gui.add_dropdown(
                "scenario", tuple(scenario_names()), initial_value=session.scenario
            )
            self.scenario_go = gui.add_button("Load scenario (restarts)")
            self.scenario_go.on_click(self._load_scenario)
            self.follow = gui.add_checkbox(
                FOLLOW_LABEL,
                True,
                hint="the camera moves with the robot (drag to orbit around it)",
            )
            self.see_through = gui.add_checkbox(
                "see-through robot",
                False,
                hint="show b, c, D, D', D'' and H through the robot's body",
            )
            if see_through is not None:
                self.see_through.on_update(lambda _: see_through(self.see_through.value))

        with gui.add_folder("Weights"):
            self.weights = _Bound(self, gui, WEIGHTS, ghost=False)
        with gui.add_folder("Controller"):
            self.controller = _Bound(self, gui, CONTROLLER, ghost=False)
        with gui.add_folder("Push (dynamic or MuJoCo plant)") as f:
            self.push_folder = f
            self.push_dir = gui.add_slider("push direction (deg)", -180, 180, 15, 90)
            self.push_force = gui.add_slider("push strength (N)", 0, 600, 10, 100)
            self.push_time = gui.add_slider("push duration (s)", 0.05, 1.0, 0.05, 0.2)
            gui.add_button("Push").on_click(self._push)

        with gui.add_folder("Presets"):
            self.preset = gui.add_dropdown(
                "preset", self._preset_labels(), initial_value=self._initial_preset_label()
            )
            gui.add_button("Load preset").on_click(self._load_preset)
            self.preset_name = gui.add_text("preset name", initial_value="my_preset")
            gui.add_button("Save preset", icon=viser.Icon.DEVICE_FLOPPY).on_click(self._save_preset)
            gui.add_button("Download YAML", icon=viser.Icon.DOWNLOAD).on_click(
                self._download_preset
            )
            self.upload = gui.add_upload_button(
                "Upload YAML", icon=viser.Icon.UPLOAD, mime_type=".yaml,.yml,text/yaml"
            )
            self.upload.on_upload(self._upload_preset)

        with gui.add_folder("Draw path"):
            self.draw_mode = gui.add_checkbox(
                "draw mode (click the ground)",
                False,
                hint="the first click starts a new path from the reference point",
            )
            self.draw_mode.on_update(self._draw_mode_changed)
            self.extend = gui.add_checkbox(
                "extend", False, hint="clicks add to the current path instead"
            )
            self.draw_hint = gui.add_markdown(DRAW_HINT, visible=False)
            self._draw_fresh = False  # the next click starts a new path
            self.drag_mode = gui.add_checkbox(
                "drag waypoints", False, hint="a gizmo on each waypoint"
            )
            self.drag_mode.on_update(lambda _: self._rebuild_gizmos(force=True))
            group = gui.add_button_group("Edit", ("Undo", "Clear", "Close loop", "Open"))
            group.on_click(self._path_button)
            gui.add_button("Export path (--path YAML)").on_click(self._export_path)
            gui.add_button("Download run CSV", icon=viser.Icon.FILE_SPREADSHEET).on_click(
                self._download_csv
            )

        with gui.add_folder("Compare (ghost robot)"):
            self.compare = gui.add_checkbox(
                "compare mode", False, hint="a second controller on the same path"
            )
            self.compare.on_update(self._compare_changed)
            self.ghost_preset = gui.add_dropdown(
                "ghost preset", self._preset_labels(), initial_value=self._ghost_default()
            )
            self.ghost_preset.on_update(self._ghost_preset_changed)
            self.ghost_weights: _Bound | None = None  # built when compare mode starts
            self._ghost_folder = gui.add_folder("ghost weights", expand_by_default=False)
            self._ghost_gui = gui
            gui.add_button("Download ghost CSV").on_click(lambda e: self._download_csv(e, True))

        with gui.add_folder("Advanced", expand_by_default=False):
            self.advanced = _Bound(self, gui, ADVANCED, ghost=False)

        self._plots = Plots(server)

    # ----------------------------------------------------------------- messages

    def say(self, text: str, error: bool = False, event: Any = None, key: str = "") -> None:
        """Show ``text`` in the message line (the one place for messages, every tab); it
        replaces the message before it. ``event`` is accepted for the callbacks' sake."""
        with self._message_lock:
            self._message = Message(text, error, key, time.monotonic())
            self.message.content = self._message.markdown()
            self.message_panel.visible = True

    def clear_message(self, key: str | None = None) -> None:
        """Clear the message (only if it is about ``key``, when given)."""
        with self._message_lock:
            if self._message is not None and key in (None, self._message.key):
                self._message = None
                self.message.content = ""
                self.message_panel.visible = False

    def accepted(self) -> None:
        """A change went through: a refusal shown before it no longer applies."""
        with self._message_lock:
            m = self._message
        if m is not None and m.error and m.key not in ("loop", "fall"):
            self.clear_message(m.key)

    def _age_message(self, now: float) -> None:
        with self._message_lock:
            m = self._message
        if m is not None and m.key != "fall" and now - m.since > MESSAGE_SECONDS[m.error]:
            self.clear_message(m.key)

    @property
    def current_message(self) -> Message | None:
        with self._message_lock:
            return self._message

    # ----------------------------------------------------------------- run

    def _toggle_play(self, event: Any) -> None:
        if self.session.playing:
            self.session.pause()
        else:
            self.session.play()

    def _run_button(self, event: Any) -> None:
        if event.target.value == "Step":
            self.session.pause()
            self.session.step()
        else:
            self.session.reset()

    def _speed_changed(self, event: Any) -> None:
        try:
            self.session.set_sim_speed(float(2.0**self.sim_speed.value))
        except PepperMPCError as exc:
            self.say(str(exc), True, event, key="sim speed")
            return
        self.accepted()

    def _path_speed(self) -> float:
        path = self.session.desired_config().path
        return float(path.speed) if path is not None else 0.5

    def _ref_speed_changed(self, event: Any) -> None:
        if getattr(_SYNC, "active", False) or math.isclose(
            self.speed.value, self._path_speed(), abs_tol=1e-9
        ):
            return
        try:
            self.session.set_speed(float(self.speed.value))
        except PepperMPCError as exc:
            self.say(str(exc), True, event, key="path.speed")
            return
        self.accepted()

    def _load_scenario(self, event: Any) -> None:
        try:
            self.session.load_scenario(self.scenario.value)
            self.say(f"Scenario {self.scenario.value!r} loaded", event=event)
        except PepperMPCError as exc:
            self.say(str(exc), True, event)

    def _push(self, event: Any) -> None:
        try:
            self.session.push(
                float(self.push_dir.value),
                float(self.push_force.value),
                float(self.push_time.value),
            )
        except PepperMPCError as exc:
            self.say(str(exc), True, event, key="push")
            return
        self.say(
            f"Pushed: {self.push_force.value:g} N toward {self.push_dir.value:g} deg "
            f"for {self.push_time.value:g} s",
            key="push",
        )

    # ----------------------------------------------------------------- presets

    def _preset_labels(self) -> tuple[str, ...]:
        return tuple(e.label for e in self.store.entries()) or ("default" + SHIPPED_SUFFIX,)

    def _initial_preset_label(self) -> str:
        labels = self._preset_labels()
        for label in (self.session.preset + SHIPPED_SUFFIX, self.session.preset):
            if label in labels:
                return label
        return labels[0]

    def _ghost_default(self) -> str:
        labels = self._preset_labels()
        return (
            "paper_set2" + SHIPPED_SUFFIX if "paper_set2" + SHIPPED_SUFFIX in labels else labels[0]
        )

    def _refresh_presets(self, select: str | None = None) -> None:
        labels = self._preset_labels()
        for dropdown in (self.preset, self.ghost_preset):
            current = dropdown.value
            dropdown.options = labels
            dropdown.value = (
                select
                if (select in labels and dropdown is self.preset)
                else (current if current in labels else labels[0])
            )

    def _load_preset(self, event: Any) -> None:
        label = self.preset.value
        try:
            config = self.store.load(label)
            self.session.set_config(config, preset=self.store.entry(label).name)
        except PepperMPCError as exc:
            self.say(str(exc), True, event)
            return
        self.say(f"Loaded preset {label!r}", event=event)

    def _save_preset(self, event: Any) -> None:
        name = self.preset_name.value
        config = self.session.desired_config()
        try:
            name = validate_name(name)
            path = self.store.save(name, config)
        except PresetExistsError:
            self._confirm_overwrite(event, name, config)
            return
        except PepperMPCError as exc:
            self.say(str(exc), True, event)
            return
        except OSError as exc:
            self.say(f"cannot write {exc.filename}: {exc.strerror}", True, event)
            return
        self._refresh_presets(select=name)
        self.session.preset = name
        self.say(f"Saved preset {name!r} to {path}", event=event, key="preset")

    def _confirm_overwrite(self, event: Any, name: str, config: Config) -> None:
        client = getattr(event, "client", None)
        if client is None:
            self.say(f"preset {name!r} exists (not overwritten)", True, event)
            return
        with client.gui.add_modal(f"Overwrite preset {name!r}?") as modal:
            client.gui.add_markdown(
                f"The user preset **{name}** exists. Replace it with the current settings?"
            )
            yes = client.gui.add_button("Overwrite", color="red")
            no = client.gui.add_button("Cancel")

            @yes.on_click
            def _(e: Any) -> None:
                try:
                    path = self.store.save(name, config, overwrite=True)
                    self.session.preset = name
                    self.say(f"Overwrote preset {name!r} ({path})", event=e, key="preset")
                except (PepperMPCError, OSError) as exc:
                    self.say(str(exc), True, e)
                modal.close()

            @no.on_click
            def _(e: Any) -> None:
                self.say(f"Preset {name!r} kept as it was", event=e)
                modal.close()

    def _download_preset(self, event: Any) -> None:
        """The current settings as YAML, named after the preset last loaded, uploaded or
        saved (what they came from)."""
        config = self.session.desired_config()
        try:
            name = validate_name(self.session.preset)
        except ConfigError:
            name = "preset"
        target = event.client if event.client is not None else self.server
        try:
            send_download(target, f"{name}.yaml", self.store.text(config, name).encode())
        except PepperMPCError as exc:
            self.say(str(exc), True, event)

    def _upload_preset(self, event: Any) -> None:
        upload = self.upload.value
        try:
            name = validate_name(upload.name)
        except ConfigError:
            name = "uploaded"
        try:
            config = self.store.parse_upload(upload.name, upload.content)
            self.session.set_config(config, preset=name)
        except PepperMPCError as exc:
            self.say(str(exc), True, event, key="upload")
            return
        self.preset_name.value = name
        self.say(f"Loaded {upload.name!r}: save it to keep it", event=event, key="upload")

    # ----------------------------------------------------------------- path

    def _draw_mode_changed(self, event: Any) -> None:
        scene = self.server.scene
        on = bool(self.draw_mode.value)
        self.draw_hint.visible = on
        if on and self._draw_callback is None:
            self._draw_fresh = True

            @scene.on_click()
            def _(click: Any) -> None:
                self._draw_click(ground_point(click.ray_origin, click.ray_direction))

            self._draw_callback = _
        elif not on and self._draw_callback is not None:
            scene.remove_click_callback(self._draw_callback)
            self._draw_callback = None
            self.clear_message("draw")

    def _draw_click(self, point: np.ndarray | None) -> None:
        """A click in draw mode: refused off the drawing area; the first one starts a new
        path from the reference point unless *extend* is ticked."""
        why = draw_refusal(point)
        if why:
            self.say(why, True, key="draw")
            return
        assert point is not None
        try:
            if self._draw_fresh and not self.extend.value:
                self.session.start_path(point)
                self.say(
                    f"New path from the reference point to ({point[0]:.2f}, {point[1]:.2f}) m",
                    key="draw",
                )
            else:
                self.session.add_waypoint(point)
                self.say(f"Waypoint added at ({point[0]:.2f}, {point[1]:.2f}) m", key="draw")
        except PepperMPCError as exc:
            self.say(str(exc), True, key="draw")
            return
        self._draw_fresh = False

    def _path_button(self, event: Any) -> None:
        action = event.target.value
        try:
            if action == "Undo":
                self.session.undo_waypoint()
            elif action == "Clear":
                self.session.clear_path()
            elif action == "Close loop":
                self.session.close_path(True)
            else:
                self.session.close_path(False)
        except PepperMPCError as exc:
            self.say(str(exc), True, event)

    def _export_path(self, event: Any) -> None:
        target = event.client if event.client is not None else self.server
        try:
            send_download(target, "path.yaml", self.session.path_yaml().encode())
        except PepperMPCError as exc:
            self.say(str(exc), True, event)

    def _download_csv(self, event: Any, ghost: bool = False) -> None:
        try:
            text = self.session.csv(ghost=ghost)
        except PepperMPCError as exc:
            self.say(str(exc), True, event)
            return
        target = event.client if event.client is not None else self.server
        try:
            send_download(target, "ghost_run.csv" if ghost else "run.csv", text.encode())
        except PepperMPCError as exc:
            self.say(str(exc), True, event)

    def _rebuild_gizmos(self, force: bool = False) -> None:
        with self._gizmo_lock:
            self._rebuild_gizmos_locked(force)

    def _rebuild_gizmos_locked(self, force: bool) -> None:
        path = self.session.desired_config().path
        waypoints = np.asarray(path.waypoints if path is not None else [], dtype=float)
        want = self.drag_mode.value and len(waypoints) <= MAX_GIZMOS
        if not want:
            for g in self._gizmos:
                g.remove()
            self._gizmos = []
            return
        if force or len(self._gizmos) != len(waypoints):
            for g in self._gizmos:
                g.remove()
            self._gizmos = []
            for i, (x, y) in enumerate(waypoints):
                gizmo = self.server.scene.add_transform_controls(
                    f"/path/gizmo_{i}",
                    scale=0.35,
                    active_axes=(True, True, False),
                    disable_rotations=True,
                    disable_sliders=False,
                    depth_test=False,
                    position=(x, y, 0.02),
                )

                @gizmo.on_update
                def _(event: Any, i: int = i, gizmo: Any = gizmo) -> None:
                    try:
                        self.session.move_waypoint(i, gizmo.position[:2])
                    except PepperMPCError as exc:
                        self.say(str(exc), True, event)

                self._gizmos.append(gizmo)
        else:
            for gizmo, (x, y) in zip(self._gizmos, waypoints, strict=True):
                if not np.allclose(gizmo.position[:2], (x, y), atol=1e-6):
                    gizmo.position = (x, y, 0.02)

    # ----------------------------------------------------------------- compare

    def _compare_changed(self, event: Any) -> None:
        running = self.session.desired_ghost()[0] is not None
        if self.compare.value and not running:
            self._start_ghost(event)
        elif not self.compare.value and running:
            self.session.set_compare(None)

    def _start_ghost(self, event: Any) -> None:
        label = self.ghost_preset.value
        try:
            config = self.store.load(label)
            self.session.set_compare(config, preset=self.store.entry(label).name)
        except PepperMPCError as exc:
            self.say(str(exc), True, event)
            self.compare.value = False

    def _ghost_preset_changed(self, event: Any) -> None:
        if not self.compare.value:
            return
        label = self.ghost_preset.value
        try:
            self.session.set_config(
                self.store.load(label), preset=self.store.entry(label).name, ghost=True
            )
        except PepperMPCError as exc:
            self.say(str(exc), True, event)

    # ----------------------------------------------------------------- sync

    def sync(self, snap: Snapshot, now: float) -> None:
        """Bring widgets to the session's state and refresh status and plots (frame loop)."""
        config = self.session.desired_config()
        if config is not self._config_seen:
            self._config_seen = config
            for bound in (self.weights, self.controller, self.advanced):
                bound.sync(config)
            if config.path is not None and not math.isclose(
                self.speed.value, config.path.speed, abs_tol=1e-9
            ):
                _SYNC.active = True
                try:
                    self.speed.value = float(min(config.path.speed, 1.4))
                finally:
                    _SYNC.active = False
            self.push_folder.visible = config.sim.kind in ("dynamic", "mujoco")
        ghost, _ = self.session.desired_ghost()
        if ghost is not self._ghost_seen:
            self._ghost_seen = ghost
            if self.ghost_weights is None and ghost is not None:
                with self._ghost_folder:
                    self.ghost_weights = _Bound(self, self._ghost_gui, WEIGHTS, ghost=True)
            if self.ghost_weights is not None:
                self.ghost_weights.sync(ghost)
        if self.compare.value != (ghost is not None):
            self.compare.value = ghost is not None  # started or stopped elsewhere
        fallen = snap.main.fallen or (snap.ghost is not None and snap.ghost.fallen)
        if fallen and not self._fallen:
            who = "The robot" if snap.main.fallen else "The ghost robot"
            self.say(f"{who} fell at t = {snap.time:.1f} s: Reset to continue.", True, key="fall")
        elif self._fallen and not fallen:
            self.clear_message("fall")
        self._fallen = fallen
        if snap.message != self._loop_message:  # the loop's word on a change it applied
            self._loop_message = snap.message
            if snap.message:
                self.say(snap.message, True, key="loop")
            else:
                self.clear_message("loop")
        self._age_message(now)
        label = "Pause" if snap.playing else "Play"
        if self.play.label != label:
            self.play.label = label
            self.play.icon = viser.Icon.PLAYER_PAUSE if snap.playing else viser.Icon.PLAYER_PLAY
        if config.path is not self._path_seen:
            self._path_seen = config.path
            self._rebuild_gizmos()
        stepped = not snap.playing and snap.seq
        run_state = (snap.playing, snap.sim_speed, snap.config_version, stepped)
        if now - self._last_plot >= PLOT_PERIOD or run_state != self._status_seq:
            # The status line shows a pause, a speed, a change or a step at once; otherwise
            # it is refreshed with the plots, at most every PLOT_PERIOD.
            self._status_seq = run_state
            text = status_markdown(snap, config)
            if text != self._last_status:
                self._last_status = text
                self.status.content = text
        if now - self._last_plot >= PLOT_PERIOD:
            self._last_plot = now
            self._plots.update(snap)
