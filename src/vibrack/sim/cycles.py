"""A physically based second renderer: the episode's state rendered by Blender Cycles.

Optional (``pip install bpy==5.0.1 --no-deps``: Blender's wheel pins numpy < 2 in its
metadata but runs on the project's numpy 2; the simulator and the demo never need it).
The same state as the MuJoCo frame: every geom of the model (boxes, spheres, cylinders,
capsules, the ground plane) at its pose of this instant, the same colours as principled
(PBR) materials (roughness from the look's shininess, metallic for bare steel rods), the
sun of the episode and a physical sky (Blender's multiple-scattering sky model), the
floodlights of a night look, and the cab camera with the render's K (square pixels,
centred principal point, vertical field of view). Labels are the episode's (geometry and
the MuJoCo depth's occlusion test), so a Cycles frame and a MuJoCo frame of one state
carry the same labels; the site camera's effects and the lens are applied after, as to a
MuJoCo frame.

Cost on 2 CPU cores: see docs/simulator.md (``benchmarks/bench_cycles.py``).
"""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager

import numpy as np

from vibrack.errors import VibrackError

#: MuJoCo geom types (``mjtGeom``) drawn here
PLANE, SPHERE, CAPSULE, ELLIPSOID, CYLINDER, BOX = 0, 2, 3, 4, 5, 6
#: site geoms of group 5 (keypoint markers) are never drawn; geoms of these groups are
DRAWN_GROUPS = (0, 1, 2)


def import_bpy():
    try:
        import bpy
    except ImportError:
        raise VibrackError(
            "missing_dependency",
            "the Cycles renderer needs Blender as a module: pip install bpy==5.0.1 --no-deps",
        ) from None
    return bpy


class CyclesRenderer:
    """Renders a MuJoCo model's state with Cycles (one Blender scene per episode).

    Args:
        model: the episode's ``mujoco.MjModel``.
        width, height: frame size px.
        samples: path-tracing samples per pixel (denoised with OpenImageDenoise).
        light: the look's light record (``sim.look``), or None for the plain sun.
        sun_dir, sun_strength: the plain look's sun (direction, relative diffuse).
    """

    def __init__(self, model, width: int, height: int, samples: int = 16, light: dict | None = None,
                 sun_dir=(-0.3, -0.4, -0.87), sun_strength: float = 0.7, shininess: float = 0.5):  # fmt: skip
        self.bpy = bpy = import_bpy()
        self.model, self.width, self.height = model, width, height
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = self.scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = samples
        scene.cycles.use_denoising = True
        scene.cycles.max_bounces = 4
        scene.render.resolution_x, scene.render.resolution_y = width, height
        scene.render.resolution_percentage = 100
        scene.render.film_transparent = False
        scene.view_settings.view_transform = "Standard"  # the camera's gamma comes later
        scene.render.image_settings.file_format = "PNG"
        scene.render.threads_mode = "FIXED"
        scene.render.threads = max(1, os.cpu_count() or 1)
        self._materials: dict[tuple, object] = {}
        self._roughness = float(np.clip(1.0 - shininess, 0.05, 1.0))
        self._objects = self._build_geoms()
        self._light(light, sun_dir, sun_strength)
        cam_data = bpy.data.cameras.new("cab")
        cam_data.sensor_fit = "VERTICAL"
        cam_data.clip_start, cam_data.clip_end = 0.02, 400.0
        self.camera = bpy.data.objects.new("cab", cam_data)
        scene.collection.objects.link(self.camera)
        scene.camera = self.camera
        self._out = tempfile.mkdtemp(prefix="vibrack-cycles-")

    # ---------------------------------------------------------------- the scene
    def _material(self, rgba, metallic: float = 0.0):
        key = tuple(np.round(rgba, 3)) + (metallic,)
        if key not in self._materials:
            m = self.bpy.data.materials.new(f"m{len(self._materials)}")
            m.use_nodes = True
            bsdf = m.node_tree.nodes["Principled BSDF"]
            bsdf.inputs["Base Color"].default_value = (*[float(c) ** 2.2 for c in rgba[:3]], 1.0)
            bsdf.inputs["Roughness"].default_value = self._roughness if metallic == 0 else 0.35
            bsdf.inputs["Metallic"].default_value = metallic
            self._materials[key] = m
        return self._materials[key]

    def _rgba(self, g: int) -> np.ndarray:
        """A geom's colour: its material's, times the mean of the material's texture
        (the ground's and the concrete's speckle textures)."""
        m = self.model
        mat = m.geom_matid[g]
        if mat < 0:
            return m.geom_rgba[g]
        rgba = m.mat_rgba[mat].copy()
        tex = int(np.max(m.mat_texid[mat]))
        if tex >= 0:
            n = m.tex_width[tex] * m.tex_height[tex] * m.tex_nchannel[tex]
            texels = m.tex_data[m.tex_adr[tex] : m.tex_adr[tex] + n].reshape(
                -1, m.tex_nchannel[tex]
            )
            rgba[:3] *= texels[:, :3].mean(axis=0) / 255.0
        return rgba

    def _build_geoms(self) -> list[tuple[int, object]]:
        bpy, m = self.bpy, self.model
        objs = []
        # the cab camera sits at the cab roof, inside the cab's box: MuJoCo's rasteriser
        # culls the box's back faces, a path tracer would see its inside, so the camera's
        # own body is hidden from camera rays (it still casts its shadow)
        try:
            cab = m.body("cab").id
        except KeyError:  # a model without a cab
            cab = -1
        for g in range(m.ngeom):
            if m.geom_group[g] not in DRAWN_GROUPS or self._rgba(g)[3] == 0:
                continue
            t, size = int(m.geom_type[g]), m.geom_size[g]
            if t == PLANE:
                bpy.ops.mesh.primitive_plane_add(size=2.0)
                scale = (size[0], size[1], 1.0)
            elif t in (SPHERE, ELLIPSOID):
                bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, segments=24, ring_count=12)
                scale = (size[0], size[0], size[0]) if t == SPHERE else tuple(size)
            elif t == BOX:
                bpy.ops.mesh.primitive_cube_add(size=2.0)
                scale = tuple(size)
            elif t in (CYLINDER, CAPSULE):
                bpy.ops.mesh.primitive_cylinder_add(radius=1.0, depth=2.0, vertices=24)
                scale = (size[0], size[0], size[1])
            else:
                continue  # meshes, height fields: the scene has none
            ob = bpy.context.active_object
            ob.scale = scale
            if m.geom_bodyid[g] == cab:
                ob.visible_camera = False
            rgba = self._rgba(g)
            steel = m.geom(g).name.startswith("rod_")
            ob.data.materials.append(self._material(rgba, 0.6 if steel else 0.0))
            objs.append((g, ob))
            if t == CAPSULE:  # its two hemispherical caps
                for sign in (-1, 1):
                    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, segments=16, ring_count=8)
                    cap = bpy.context.active_object
                    cap.scale = (size[0],) * 3
                    cap.data.materials.append(self._material(rgba))
                    objs.append((g, (cap, sign * size[1])))
        return objs

    def _light(self, light: dict | None, sun_dir, sun_strength: float) -> None:
        bpy, scene = self.bpy, self.scene
        if light is not None:
            sun_dir, rgb = light["sun_dir"], light["sun_rgb"]
            sky_strength = max(0.05, light["ambient"])
            floods = light.get("floods", [])
        else:
            rgb, sky_strength, floods = (sun_strength,) * 3, 0.35, []
        d = np.asarray(sun_dir, float)
        d /= np.linalg.norm(d)
        sun = bpy.data.lights.new("sun", type="SUN")
        sun.energy = 3.0 * float(max(rgb))
        sun.color = tuple(float(c) / max(max(rgb), 1e-6) for c in rgb)
        ob = bpy.data.objects.new("sun", sun)
        # a sun lamp shines along its local -z
        ob.rotation_mode = "QUATERNION"
        ob.rotation_quaternion = _quat_from_to((0.0, 0.0, -1.0), d)
        scene.collection.objects.link(ob)
        world = bpy.data.worlds.new("sky")
        scene.world = world
        world.use_nodes = True
        nodes, links = world.node_tree.nodes, world.node_tree.links
        sky = nodes.new("ShaderNodeTexSky")
        sky.sky_type = "MULTIPLE_SCATTERING"
        sky.sun_elevation = float(np.arcsin(np.clip(-d[2], -1, 1)))
        sky.sun_rotation = float(np.arctan2(-d[1], -d[0]))
        background = nodes["Background"]
        background.inputs["Strength"].default_value = 0.25 * sky_strength
        links.new(sky.outputs["Color"], background.inputs["Color"])
        for i, f in enumerate(floods):
            spot = bpy.data.lights.new(f"flood_{i}", type="SPOT")
            spot.energy = 6000.0 * f["power"]
            spot.spot_size = np.deg2rad(110)
            o = bpy.data.objects.new(f"flood_{i}", spot)
            o.location = f["pos"]
            aim = -np.asarray(f["pos"], float) + [6.0, 0.0, 0.0]
            o.rotation_mode = "QUATERNION"
            o.rotation_quaternion = _quat_from_to((0.0, 0.0, -1.0), aim / np.linalg.norm(aim))
            scene.collection.objects.link(o)

    # ---------------------------------------------------------------- a frame
    def render(self, data, pose) -> np.ndarray:
        """(H, W, 3) uint8 RGB of the state ``data`` seen by ``pose`` (the render camera:
        ``sim.camera.CameraPose``, pinhole)."""
        from mathutils import Matrix

        for g, ob in self._objects:
            R = data.geom_xmat[g].reshape(3, 3)
            p = data.geom_xpos[g]
            if isinstance(ob, tuple):  # a capsule's cap, along the geom's z
                ob, offset = ob
                p = p + R[:, 2] * offset
            M = np.eye(4)
            M[:3, :3], M[:3, 3] = R, p
            scale = np.diag([*ob.scale, 1.0])
            ob.matrix_world = Matrix((M @ scale).tolist())
        R_cam = pose.R_wc @ np.diag([1.0, -1.0, -1.0])  # Blender cameras look along -z, y up
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R_cam, pose.centre
        self.camera.matrix_world = Matrix(M.tolist())
        self.camera.data.angle_y = float(
            2 * np.arctan((self.height / 2) / pose.intrinsics.focal_px)
        )
        path = os.path.join(self._out, "frame.png")
        self.scene.render.filepath = path
        with _quiet_stdout():  # Blender prints a line per tile and sample
            self.bpy.ops.render.render(write_still=True)
        import cv2

        img = cv2.imread(path, cv2.IMREAD_COLOR)
        if img is None:
            raise VibrackError("render_failed", f"Cycles wrote no frame to {path}")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    def close(self) -> None:
        import shutil

        shutil.rmtree(self._out, ignore_errors=True)


@contextmanager
def _quiet_stdout():
    """Blender's render log off the terminal (file descriptor 1, where it writes)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _quat_from_to(a, b) -> tuple[float, float, float, float]:
    """(w, x, y, z) rotating unit vector ``a`` onto ``b``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    v, c = np.cross(a, b), float(np.dot(a, b))
    if c < -1 + 1e-9:  # opposite: any perpendicular axis
        axis = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return (0.0, *axis)
    q = np.array([1 + c, *v])
    q /= np.linalg.norm(q)
    return tuple(float(x) for x in q)
