"""The robot's meshcat scene, shared by the live viewer and the replay: robot, ground, contact points, camera.

Scene tree (meshcat paths)::

    /meshcat/stage                 display offset: translation (-x_view, 0, -z_view), so the view centre is at
      /kangaroo/visuals/<geom>     the origin, where meshcat's orbit camera looks (see below)
      /ground                      grey slab, top face at z = 0 (flat ground), or the terrain's profile h(x) as a
                                   mesh (uneven ground, an incline), dark ticks every 0.1 m along x
      /contacts/<i>                small spheres at the contact points
    /Cameras/default               identity; the camera sits at (0, -d, 0) in the world: on -y, looking at +y,
                                   so x (forward) runs to the right and z up, side-on to the sagittal plane; or
                                   (the top view, for the 3-D robot) at (0, 0, d) looking down, x to the right
                                   and y up on the page
      /path                        (top view) the base's path on the ground, a line

Why the stage offset: meshcat 0.3.2's orbit controls always look at the world origin and Pinocchio's camera
helpers (set_cam_target / set_cam_pos) do not exist in it, so the camera is placed through ``/Cameras/default``
directly and the scene is shifted under it instead of moving the camera's target.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import meshcat.geometry as mg
import meshcat.transformations as tf
import numpy as np
import pinocchio as pin
from pinocchio.visualize import MeshcatVisualizer

from kangaroo_pin.sim.terrain import Terrain

__all__ = ["RobotScene", "model_contact_points", "SceneStyle", "ground_profile_m"]

_LEGS = ("left", "right")


@dataclass(frozen=True)
class SceneStyle:
    """Colours and sizes of the scene elements (RGB in [0, 1])."""

    background_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ground_rgb: tuple[float, float, float] = (0.55, 0.55, 0.55)
    tick_rgb: tuple[float, float, float] = (0.25, 0.25, 0.25)
    contact_rgb: tuple[float, float, float] = (0.75, 0.0, 0.75)
    contact_radius_m: float = 0.012
    ground_thickness_m: float = 0.02
    ground_depth_m: float = 0.6
    tick_spacing_m: float = 0.1
    fov_deg: float = 40.0
    profile_step_m: float = 0.01


def ground_profile_m(terrain: Terrain, x_range_m: tuple[float, float], step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(x, h(x)) of the ground's surface over ``x_range_m`` every ``step_m`` [m] (both ends included)."""
    x0, x1 = float(x_range_m[0]), float(x_range_m[1])
    x = np.linspace(x0, x1, max(2, int(np.ceil((x1 - x0) / step_m)) + 1))
    return x, np.array([terrain.height_m(float(xi)) for xi in x])


def _profile_mesh(x: np.ndarray, h: np.ndarray, depth_m: float, bottom_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (4 per abscissa: front/back top, front/back bottom) and triangles of a ground slab whose top follows
    h(x): the top surface and the front face (y = -depth/2, the one the side camera sees), wound to face out."""
    n = len(x)
    verts = np.empty((4 * n, 3))
    for i, (xi, hi) in enumerate(zip(x, h)):
        verts[4 * i : 4 * i + 4] = [
            (xi, -depth_m / 2, hi),
            (xi, depth_m / 2, hi),
            (xi, -depth_m / 2, bottom_m),
            (xi, depth_m / 2, bottom_m),
        ]
    faces = []
    for i in range(n - 1):
        a, b = 4 * i, 4 * (i + 1)
        faces += [(a, b, b + 1), (a, b + 1, a + 1)]  # top, facing +z
        faces += [(a, a + 2, b + 2), (a, b + 2, b)]  # front, facing -y
    return verts, np.array(faces, dtype=np.uint32)


def _rgb_int(rgb: tuple[float, float, float]) -> int:
    r, g, b = (int(round(255 * c)) for c in rgb)
    return (r << 16) + (g << 8) + b


def model_contact_points(robot: Any, q: np.ndarray, *, tol_m: float = 0.002, data: Any = None) -> np.ndarray:
    """Ground contact points of the rims estimated from the model: for each leg whose rim centre is within
    ``tol_m`` of rim-radius height, the point on the ground below the centre; shape (k, 3) [m].

    Used by the replay when the log carries no contact points. It ignores whether that point lies on the
    arc's span, so treat it as a display aid, not a contact model.
    """
    d = data if data is not None else robot.create_data()
    pin.forwardKinematics(robot.model, d, np.asarray(q, dtype=float))
    r = robot.params.rim_radius_m
    pts = []
    for leg in _LEGS:
        c = pin.updateFramePlacement(robot.model, d, robot.frame_id(f"arc_centre_{leg}")).translation
        if c[2] - r <= tol_m:
            pts.append([c[0], c[1], 0.0])
    return np.array(pts, dtype=float).reshape(-1, 3)


class RobotScene:
    """Draw the robot and its surroundings on a ``meshcat.Visualizer``.

    Args:
        vis: a connected meshcat Visualizer.
        robot: a KangarooModel (``load_robot()``); its URDF's visual primitives are drawn.
        ground_x_range_m: x extent of the ground slab [m].
        n_contacts: contact-point spheres to create (hidden until used).
        terrain: the ground to draw (default flat at z = 0; uneven ground and inclines as their profile).
        style: colours and sizes.
    """

    STAGE = "stage"

    def __init__(
        self,
        vis: Any,
        robot: Any,
        *,
        ground_x_range_m: tuple[float, float] = (-1.0, 3.0),
        ground_y_range_m: tuple[float, float] | None = None,
        n_contacts: int = 2,
        style: SceneStyle | None = None,
        terrain: Terrain | None = None,
    ) -> None:
        self.vis = vis
        self.robot = robot
        self.style = style or SceneStyle()
        self.visual_model = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.GeometryType.VISUAL)
        self.data = robot.model.createData()
        self.visual_data = pin.GeometryData(self.visual_model)
        self._pin_viz = MeshcatVisualizer(
            robot.model,
            collision_model=None,
            visual_model=self.visual_model,
            data=self.data,
            visual_data=self.visual_data,
        )
        self._pin_viz.initViewer(viewer=vis)
        self._pin_viz.loadViewerModel(rootNodeName=f"{self.STAGE}/kangaroo")
        self.geometry_paths = [
            self._pin_viz.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in self.visual_model.geometryObjects
        ]
        self.terrain = terrain
        half = self.style.ground_depth_m / 2.0
        self._y_range = (
            (-half, half) if ground_y_range_m is None else (float(ground_y_range_m[0]), float(ground_y_range_m[1]))
        )
        self._setup_environment(ground_x_range_m)
        self.contact_paths = [f"{self.STAGE}/contacts/{i}" for i in range(n_contacts)]
        self._contact_visible = [False] * n_contacts
        self._make_contacts()
        self.set_view_centre(0.0, 0.0)
        self.set_side_camera(1.5)

    # ------------------------------------------------------------------ environment
    def _setup_environment(self, x_range: tuple[float, float]) -> None:
        s = self.style
        v = self.vis
        v["/Grid"].set_property("visible", False)
        v["/Axes"].set_property("visible", False)
        v["/Background"].set_property("top_color", list(s.background_rgb))
        v["/Background"].set_property("bottom_color", list(s.background_rgb))
        x0, x1 = float(x_range[0]), float(x_range[1])
        y0, y1 = self._y_range
        ground = v[f"{self.STAGE}/ground"]
        surface = self.terrain if self.terrain is not None and not self.terrain.is_flat else None
        if surface is None:
            ground["slab"].set_object(
                mg.Box([x1 - x0, y1 - y0, s.ground_thickness_m]),
                mg.MeshLambertMaterial(color=_rgb_int(s.ground_rgb)),
            )
            ground["slab"].set_transform(
                tf.translation_matrix([(x0 + x1) / 2, (y0 + y1) / 2, -s.ground_thickness_m / 2])
            )
        else:
            xs, hs = ground_profile_m(surface, (x0, x1), s.profile_step_m)
            verts, faces = _profile_mesh(xs, hs, s.ground_depth_m, float(hs.min()) - s.ground_thickness_m)
            # unlit: the mesh carries no normals for a lit material to shade
            ground["profile"].set_object(
                mg.TriangularMeshGeometry(verts, faces), mg.MeshBasicMaterial(color=_rgb_int(s.ground_rgb))
            )
        # ticks on the front face (seen by the side camera): motion cues and a length scale
        n = int(np.floor((x1 - x0) / s.tick_spacing_m)) + 1
        tick_geom = mg.Box([0.004, 0.002, s.ground_thickness_m])
        tick_mat = mg.MeshLambertMaterial(color=_rgb_int(s.tick_rgb))
        for i in range(n):
            x = x0 + i * s.tick_spacing_m
            top = surface.height_m(x) if surface is not None else 0.0
            node = ground[f"ticks/{i}"]
            node.set_object(tick_geom, tick_mat)
            node.set_transform(tf.translation_matrix([x, y0 - 0.001, top - s.ground_thickness_m / 2]))

    def _make_contacts(self) -> None:
        mat = mg.MeshLambertMaterial(color=_rgb_int(self.style.contact_rgb))
        for path in self.contact_paths:
            self.vis[path].set_object(mg.Sphere(self.style.contact_radius_m), mat)
            self.vis[path].set_property("visible", False)

    # ------------------------------------------------------------------ camera and view
    def set_side_camera(self, distance_m: float) -> None:
        """Camera at (0, -distance_m, 0) looking at +y (x to the right, z up), vertical field of view
        ``style.fov_deg``. Set through ``/Cameras/default`` directly (Pinocchio's helpers fail on meshcat 0.3.2).
        """
        self.vis["/Cameras/default"].set_transform(tf.identity_matrix())
        cam = self.vis["/Cameras/default/rotated/<object>"]
        # the "rotated" node turns three.js's y-up into z-up: local (x, y, z) is world (x, -z, y)
        cam.set_property("position", [0.0, 0.0, float(distance_m)])
        cam.set_property("fov", float(self.style.fov_deg))
        self.camera_distance_m = float(distance_m)

    def set_top_camera(self, distance_m: float) -> None:
        """Camera at (0, 0, distance_m) looking down (x to the right, y up on the page), vertical field of view
        ``style.fov_deg``; a hair off the vertical (1e-3 of the distance towards -y) so that the orbit controls'
        up direction stays defined."""
        self.vis["/Cameras/default"].set_transform(tf.identity_matrix())
        cam = self.vis["/Cameras/default/rotated/<object>"]
        d = float(distance_m)
        cam.set_property("position", [0.0, d, 1e-3 * d])  # local (x, y, z) is world (x, -z, y)
        cam.set_property("fov", float(self.style.fov_deg))
        self.camera_distance_m = d

    def set_view_centre(self, x_m: float, z_m: float, y_m: float = 0.0) -> None:
        """Put world point (x_m, y_m, z_m) at the centre of the view (shifts the stage)."""
        self.view_centre_m = (float(x_m), float(z_m))
        self.view_centre_y_m = float(y_m)
        self.vis[self.STAGE].set_transform(tf.translation_matrix([-x_m, -y_m, -z_m]))

    def draw_path(self, xy_m: np.ndarray, rgb: tuple[float, float, float] = (0.8, 0.1, 0.1)) -> None:
        """The base's path (n, 2) world (x, y) [m] as a line just above flat ground (the top view's trace)."""
        pts = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        xyz = np.column_stack([pts, np.full(len(pts), 0.002)]).T.astype(np.float32)
        self.vis[f"{self.STAGE}/path"].set_object(
            mg.Line(mg.PointsGeometry(xyz), mg.LineBasicMaterial(color=_rgb_int(rgb), linewidth=2))
        )

    @staticmethod
    def distance_to_fit(span_x_m: float, span_z_m: float, fov_deg: float, aspect: float = 4.0 / 3.0) -> float:
        """Camera distance [m] at which a span_x by span_z rectangle (in the y = 0 plane) fills the view."""
        t = np.tan(np.radians(fov_deg) / 2.0)
        return float(max(span_x_m / 2.0 / (aspect * t), span_z_m / 2.0 / t))

    # ------------------------------------------------------------------ robot
    def placements(self, q: np.ndarray) -> list[np.ndarray]:
        """World transforms (4x4) of every visual geometry at configuration q, in ``geometry_paths`` order."""
        pin.forwardKinematics(self.robot.model, self.data, np.asarray(q, dtype=float))
        pin.updateGeometryPlacements(self.robot.model, self.data, self.visual_model, self.visual_data)
        return [self.visual_data.oMg[i].homogeneous for i in range(self.visual_model.ngeoms)]

    def display(self, q: np.ndarray) -> None:
        """Place the robot at configuration q (Pinocchio's MeshcatVisualizer.display)."""
        self._pin_viz.display(np.asarray(q, dtype=float))

    def show_contacts(self, points: np.ndarray | None) -> None:
        """Show spheres at ``points`` (k, 3) [m] (world), hide the rest; None or empty hides all."""
        pts = np.zeros((0, 3)) if points is None else np.asarray(points, dtype=float).reshape(-1, 3)
        if len(pts) > len(self.contact_paths):
            pts = pts[: len(self.contact_paths)]
        for i, path in enumerate(self.contact_paths):
            show = i < len(pts)
            if show:
                self.vis[path].set_transform(tf.translation_matrix(pts[i]))
            if show != self._contact_visible[i]:
                self.vis[path].set_property("visible", show)
                self._contact_visible[i] = show
