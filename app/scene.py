"""The 3D scene: places what a :class:`~app.view.Snapshot` says, nothing more.

Every node is created once (:meth:`Scene.__init__`); :meth:`Scene.draw` moves them, inside
``server.atomic()`` so that a frame reaches the browsers whole. Geometry (vertices of D, D',
D'', H, the robot's pose, horizons, trails) comes computed in the snapshot; this module only
lifts 2-D points to a height, joins them into segments and picks colours.

Node names (stable; the browser tests read them): ``/robot`` (the robot frame, with ``b``),
``/robot/upper`` (the leaning group, with ``c``), ``/ghost``, ``/shapes`` and
``/shapes_turning`` (frames at b holding D, D', D'', H), ``/points/*``, ``/path/*``,
``/horizon/*``, ``/trail/*``. Every frame only moves nodes; vertices are re-sent when they
change (the path, the horizons and trails once a period, the shapes when the robot's
dimensions change).
"""

from __future__ import annotations

import numpy as np
import viser

from .robot_mesh import pepper_parts
from .view import LaneView, LocalShapes, Snapshot

# Colours (RGB 0-255).
C_TRIANGLE = (40, 40, 48)
C_CIRCLE = (120, 120, 130)
C_OCTAGON = (30, 150, 60)
C_RECT = (150, 90, 200)
C_BASE = (30, 110, 230)
C_BODY = (220, 60, 160)
C_COP_OK = (20, 180, 70)
C_COP_NEAR = (240, 160, 20)
C_COP_OUT = (230, 30, 30)
C_PATH = (60, 60, 60)
C_WAYPOINT = (250, 120, 20)
C_REF = (250, 200, 0)
C_HORIZON_COP = (230, 60, 40)
C_GHOST = (255, 140, 30)
C_GROUND = (245, 245, 245)

#: Octagon use (``LaneView.cop_ratio``) above which the CoP is drawn orange, then red.
COP_NEAR = 0.8
COP_LIMIT = 0.999

_Z_GROUND = 0.004  # lines drawn just above the ground (m)
#: Opacity of the base skirt and wheels (the upper body is opaque).
BASE_OPACITY = 0.45
#: Opacity of the upper body in see-through mode.
SEE_THROUGH_OPACITY = 0.3


def _lift(points: np.ndarray, z: float) -> np.ndarray:
    """(K, 2) ground points to (K, 3) at height z."""
    points = np.asarray(points, dtype=np.float32).reshape(-1, 2)
    return np.column_stack([points, np.full(len(points), z, dtype=np.float32)])


def _polyline(points: np.ndarray, z: float, closed: bool = False) -> np.ndarray:
    """(K, 2) points to (K - 1, 2, 3) segments (K segments when closed)."""
    p = _lift(points, z)
    if closed and len(p) > 1:
        p = np.vstack([p, p[:1]])
    if len(p) < 2:
        return np.zeros((1, 2, 3), dtype=np.float32)
    return np.stack([p[:-1], p[1:]], axis=1)


def _fading(count: int, color: tuple[int, int, int]) -> np.ndarray:
    """Per-segment colours (count, 2, 3) from the ground's colour (oldest) to ``color``."""
    a = np.linspace(0.0, 1.0, count + 1, dtype=np.float32)[:, None]
    ramp = (1 - a) * np.array(C_GROUND, np.float32) + a * np.array(color, np.float32)
    ramp = ramp.astype(np.uint8)
    return np.stack([ramp[:-1], ramp[1:]], axis=1)


def cop_color(ratio: float, margin_d: float) -> tuple[int, int, int]:
    """Green inside D'', orange near its boundary, red on it or outside D."""
    if margin_d < 0.0 or ratio >= COP_LIMIT:
        return C_COP_OUT
    if ratio >= COP_NEAR:
        return C_COP_NEAR
    return C_COP_OK


class _RobotNodes:
    """The mesh of one robot: a frame for the base, a frame at the pivot for the lean."""

    def __init__(
        self,
        server: viser.ViserServer,
        root: str,
        opacity: float | None,
        tint: tuple[int, int, int] | None,
    ) -> None:
        self.upper_meshes: list = []
        self.root = server.scene.add_frame(root, show_axes=False)
        self.upper = server.scene.add_frame(f"{root}/upper", show_axes=False)
        for part in pepper_parts():
            color = part.color if tint is None else tint
            lower = part.group == "lower"
            name = f"{root}/{part.name}" if lower else f"{root}/upper/{part.name}"
            # The skirt is see-through so that D, D', D'' and the CoP under it stay visible.
            alpha = opacity if opacity is not None else (BASE_OPACITY if lower else None)
            mesh = server.scene.add_mesh_simple(
                name,
                part.vertices,
                part.faces,
                color=color,
                opacity=alpha,
                cast_shadow=opacity is None,
            )
            if not lower and opacity is None:
                self.upper_meshes.append(mesh)

    def see_through(self, on: bool) -> None:
        """Make the upper body translucent (to see c and b inside it) or opaque."""
        for mesh in self.upper_meshes:
            mesh.opacity = SEE_THROUGH_OPACITY if on else None

    def add_mass_points(
        self,
        server: viser.ViserServer,
        color_b: tuple[int, int, int],
        color_c: tuple[int, int, int],
        line: tuple[int, int, int],
    ) -> None:
        """b, c and the line b - c, carried by the robot: c sits on the lean axis at the
        height h (that is how the pose is computed), b at l under the pivot."""
        root = self.root.name
        seg = np.zeros((2, 2, 3), dtype=np.float32)
        self.b = server.scene.add_icosphere(f"{root}/b", radius=0.03, color=color_b, subdivisions=2)
        self.c = server.scene.add_icosphere(
            f"{root}/upper/c", radius=0.035, color=color_c, subdivisions=2
        )
        self.b_to_pivot = server.scene.add_line_segments(
            f"{root}/b_to_pivot", seg[:1], line, thickness=0.01
        )
        self.pivot_to_c = server.scene.add_line_segments(
            f"{root}/upper/pivot_to_c", seg[:1], line, thickness=0.01
        )
        self._heights: tuple[float, float] | None = None

    def place(self, view: LaneView) -> None:
        robot = view.robot
        self.root.position = robot.position
        self.root.wxyz = robot.wxyz
        self.upper.position = robot.pivot
        self.upper.wxyz = robot.upper_wxyz
        heights = (view.base_height, view.body_height)
        if heights != self._heights:  # l or h changed: move the points along the axis
            self._heights = heights
            pivot = float(robot.pivot[2])
            self.b.position = (0.0, 0.0, view.base_height)
            self.c.position = (0.0, 0.0, view.body_height - pivot)
            self.b_to_pivot.points = np.array(
                [[[0, 0, view.base_height], [0, 0, pivot]]], np.float32
            )
            self.pivot_to_c.points = np.array(
                [[[0, 0, 0], [0, 0, view.body_height - pivot]]], np.float32
            )

    @property
    def visible(self) -> bool:
        return self.root.visible

    @visible.setter
    def visible(self, value: bool) -> None:
        if self.root.visible != value:
            self.root.visible = value


class Scene:
    """All scene nodes of the dashboard, shared by every client."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        sc = server.scene
        sc.set_up_direction("+z")
        sc.add_grid(
            "/grid",
            width=12.0,
            height=12.0,
            cell_size=0.25,
            section_size=1.0,
            position=(1.25, 1.0, 0.0),
            plane_opacity=0.0,
            cell_color=(215, 215, 220),
            section_color=(175, 175, 185),
        )
        self.robot = _RobotNodes(server, "/robot", None, None)
        self.ghost = _RobotNodes(server, "/ghost", 0.35, C_GHOST)
        self.ghost.visible = False
        seg = np.zeros((1, 2, 3), dtype=np.float32)
        self.robot.add_mass_points(server, C_BASE, C_BODY, (90, 90, 110))
        self.ghost.add_mass_points(server, C_GHOST, C_GHOST, C_GHOST)
        # The support shapes live in two frames that follow b: D'' and D' in world axes,
        # D (and H in follow_path yaw mode) turning with the base. A frame only moves them.
        self.shapes = sc.add_frame("/shapes", show_axes=False)
        self.shapes_turning = sc.add_frame("/shapes_turning", show_axes=False)
        self.triangle = sc.add_line_segments(
            "/shapes_turning/triangle_D", seg, C_TRIANGLE, thickness=0.014
        )
        self.circle = sc.add_line_segments("/shapes/circle_D1", seg, C_CIRCLE, thickness=0.008)
        self.octagon = sc.add_line_segments("/shapes/octagon_D2", seg, C_OCTAGON, thickness=0.012)
        self.rectangle = sc.add_line_segments("/shapes/rectangle_H", seg, C_RECT, thickness=0.01)
        self.rectangle_turning = sc.add_line_segments(
            "/shapes_turning/rectangle_H", seg, C_RECT, thickness=0.01, visible=False
        )
        self._local_shapes: LocalShapes | None = None
        self._rect_turns = False
        self.c_ground = sc.add_icosphere(
            "/points/c_ground", radius=0.022, color=C_BODY, subdivisions=2, scale=(1.0, 1.0, 0.25)
        )
        self.cop = sc.add_icosphere(
            "/points/cop", radius=0.03, color=C_COP_OK, subdivisions=2, scale=(1.0, 1.0, 0.3)
        )
        self.cop_color = C_COP_OK
        self.path = sc.add_line_segments("/path/line", seg, C_PATH, thickness=0.012)
        self.waypoints = sc.add_point_cloud(
            "/path/waypoints",
            np.zeros((1, 3), np.float32),
            C_WAYPOINT,
            point_size=0.045,
            point_shape="circle",
            precision="float32",
        )
        self.ref = sc.add_icosphere("/path/reference", radius=0.04, color=C_REF, subdivisions=2)
        self.ref_horizon = sc.add_point_cloud(
            "/path/reference_horizon",
            np.zeros((1, 3), np.float32),
            C_REF,
            point_size=0.03,
            point_shape="circle",
            precision="float32",
        )
        self.h_base = sc.add_line_segments("/horizon/base", seg, C_BASE, thickness=0.012)
        self.h_body = sc.add_line_segments("/horizon/body", seg, C_BODY, thickness=0.01)
        self.h_cop = sc.add_line_segments("/horizon/cop", seg, C_HORIZON_COP, thickness=0.008)
        self.trail_base = sc.add_line_segments("/trail/base", seg, C_BASE, thickness=0.01)
        self.trail_cop = sc.add_line_segments("/trail/cop", seg, C_COP_OK, thickness=0.008)
        self.g_cop = sc.add_icosphere(
            "/ghost_points/cop",
            radius=0.03,
            color=C_GHOST,
            subdivisions=2,
            scale=(1.0, 1.0, 0.3),
            visible=False,
        )
        self.g_h_base = sc.add_line_segments(
            "/ghost_horizon/base", seg, C_GHOST, thickness=0.01, visible=False
        )
        self.g_trail = sc.add_line_segments(
            "/ghost_trail/base", seg, C_GHOST, thickness=0.008, visible=False
        )
        self.fall = sc.add_label("/fall_label", "FALLEN", visible=False, font_screen_scale=2.0)
        self._seq = -1
        self._ghost_on = False
        self._path_drawn: object = None

    def draw(self, snap: Snapshot) -> None:
        """Place everything: poses every call, the rest when the snapshot is new."""
        with self.server.atomic():
            self._draw_robot(snap.main, self.robot)
            if snap.ghost is not None:
                self._draw_robot(snap.ghost, self.ghost)
            if snap.seq != self._seq:
                self._seq = snap.seq
                self._draw_period(snap)

    def _draw_robot(self, view: LaneView, nodes: _RobotNodes) -> None:
        """Every frame: only node poses move (no geometry is re-sent)."""
        nodes.place(view)
        p = view.pose
        if nodes is self.robot:
            self._shape_geometry(view)
            self.shapes.position = (p.base[0], p.base[1], 0.0)
            self.shapes_turning.position = (p.base[0], p.base[1], 0.0)
            self.shapes_turning.wxyz = view.yaw_wxyz
            # H bounds c - b: drawn on the ground around b, with c's ground point inside it.
            self.c_ground.position = (p.body[0], p.body[1], 0.008)
            self.cop.position = (p.cop[0], p.cop[1], 0.01)
            color = cop_color(view.cop_ratio, view.margin_d)
            if color != self.cop_color:
                self.cop.color = color
                self.cop_color = color
        else:
            self.g_cop.position = (p.cop[0], p.cop[1], 0.012)

    def _shape_geometry(self, view: LaneView) -> None:
        """Re-send the shapes' vertices only when r, k_x, k_y or the yaw mode change."""
        local = view.local_shapes
        if local is not self._local_shapes:
            self._local_shapes = local
            self.triangle.points = _polyline(local.triangle, _Z_GROUND, closed=True)
            self.circle.points = _polyline(local.circle, _Z_GROUND)
            self.octagon.points = _polyline(local.octagon, _Z_GROUND * 2, closed=True)
            rect = _polyline(local.rectangle, _Z_GROUND * 3, closed=True)
            self.rectangle.points = rect
            self.rectangle_turning.points = rect
        if view.rectangle_turns != self._rect_turns:
            self._rect_turns = view.rectangle_turns
            self.rectangle.visible = not view.rectangle_turns
            self.rectangle_turning.visible = view.rectangle_turns

    def _draw_period(self, snap: Snapshot) -> None:
        m = snap.main
        if snap.config.path is not self._path_drawn:  # the path: only when it changes
            self._path_drawn = snap.config.path
            self.path.points = _polyline(snap.path_line, _Z_GROUND)
            self.waypoints.points = _lift(snap.path_waypoints, 0.02)
        self.ref.position = (m.reference[0], m.reference[1], 0.02)
        self.ref_horizon.points = _lift(m.reference_horizon, 0.015)
        self.h_base.points = _polyline(np.vstack([m.pose.base, m.horizon_base]), 0.02)
        self.h_body.points = _polyline(np.vstack([m.pose.body, m.horizon_body]), m.body_height)
        self.h_cop.points = _polyline(np.vstack([m.pose.cop, m.horizon_cop]), 0.012)
        self._trail(self.trail_base, m.trail_base, 0.006, C_BASE)
        self._trail(self.trail_cop, m.trail_cop, 0.008, C_COP_OK)
        fallen = m.fallen or (snap.ghost is not None and snap.ghost.fallen)
        if fallen:
            who = m if m.fallen else snap.ghost
            self.fall.position = (who.pose.base[0], who.pose.base[1], 1.5)
        if self.fall.visible != fallen:
            self.fall.visible = fallen
        g = snap.ghost
        on = g is not None
        if on != self._ghost_on:
            self._ghost_on = on
            for node in (self.g_cop, self.g_h_base, self.g_trail):
                node.visible = on
            self.ghost.visible = on
        if g is not None:
            self.g_h_base.points = _polyline(np.vstack([g.pose.base, g.horizon_base]), 0.022)
            self._trail(self.g_trail, g.trail_base, 0.007, C_GHOST)

    @staticmethod
    def _trail(handle, points: np.ndarray, z: float, color: tuple[int, int, int]) -> None:
        if len(points) < 2:
            handle.visible = False
            return
        segments = _polyline(points, z)
        handle.points = segments
        handle.colors = _fading(len(segments), color)
        if not handle.visible:
            handle.visible = True
