"""Build the MuJoCo model of a run: the MJCF template filled from the scenario.

``assets/vibrator_site.xml`` holds the scene and the machine; this module fills its
placeholders: dimensions (machine, block, rack from ``vibrack.rack``), the rack's
frame tubes, rods and keypoint sites, the cameras, distractors, and the seeded
randomisation of light, colours and camera mount (declared in one place:
:func:`randomise`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from string import Template

import numpy as np

from vibrack.camera import PLACEMENT_TOLERANCE_M, CameraPlacement
from vibrack.rack import EDGES_A, EDGES_B, EDGES_C, RackDimensions
from vibrack.sim.scenario import Scenario

ASSETS = Path(__file__).parent / "assets"

#: machine geometry fixed by the template (metres, machine frame: x forward, z up)
UPPER_Z_M = 1.15  # swing bearing height above the ground
BOOM_FOOT_X_M = 0.7  # boom foot ahead of the swing axis
BOOM_FOOT_Z_M = 0.9  # boom foot above the swing bearing
CAB_OFFSET_M = (0.2, 1.25)  # cab body origin in the upper frame (left of the boom)
RACK_DROP_M = 0.65  # mount pin to the rack's top face
FRAME_TUBE_RADIUS_M = 0.04
PERSON_HEIGHT_M = 1.75


def installed_camera_placement(scenario: Scenario) -> CameraPlacement:
    """The cab camera's offset from the arm plane as an integrator would measure it on
    this machine: the scenario's nominal mount (the boom lies in the upper frame's
    y = 0 plane, y left), its tolerance the episodes' position jitter (at least the
    5 cm of a tape measurement).  Each episode's camera is off by that jitter."""
    left_m = CAB_OFFSET_M[1] + scenario.camera.position_m[1]
    tolerance_m = max(PLACEMENT_TOLERANCE_M, scenario.camera.jitter_position_m)
    return CameraPlacement(float(left_m), float(tolerance_m))


@dataclass
class SceneVariation:
    """The seeded choices of one episode (recorded with the data set)."""

    sun_dir: tuple[float, float, float]
    sun_diffuse: float
    ambient: float
    colours: dict[str, str]
    camera_position_m: tuple[float, float, float]
    camera_ypr_deg: tuple[float, float, float]
    distractor_kinds: list[str] = field(default_factory=list)


def _rgb(rng, lo, hi) -> str:
    return " ".join(f"{v:.3f}" for v in rng.uniform(lo, hi))


def randomise(scenario: Scenario, rng: np.random.Generator) -> SceneVariation:
    """Every random choice of the scene, drawn from one generator (declared, not scattered)."""
    r = scenario.randomization
    if r.light:
        az, el = rng.uniform(0, 2 * np.pi), rng.uniform(np.deg2rad(25), np.deg2rad(75))
        sun = (-np.cos(el) * np.cos(az), -np.cos(el) * np.sin(az), -np.sin(el))
        diffuse, ambient = rng.uniform(0.45, 0.9), rng.uniform(0.25, 0.45)
    else:
        sun, diffuse, ambient = (-0.3, -0.4, -0.87), 0.7, 0.35
    if r.colours:
        grey, rod = rng.uniform(0.45, 0.72), rng.uniform(0.25, 0.6)
        colours = {
            "concrete_rgb": _rgb(rng, [grey - 0.03] * 3, [grey + 0.03] * 3),
            "concrete_rgb2": _rgb(rng, [grey - 0.12] * 3, [grey - 0.05] * 3),
            "rack_rgba": _rgb(rng, [0.75, 0.4, 0.0], [0.95, 0.75, 0.15]) + " 1",
            "rod_rgba": _rgb(rng, [rod - 0.03] * 3, [rod + 0.03] * 3) + " 1",
            "mount_rgba": _rgb(rng, [0.1, 0.1, 0.1], [0.35, 0.35, 0.35]) + " 1",
            "machine_rgba": _rgb(rng, [0.7, 0.5, 0.0], [0.95, 0.8, 0.15]) + " 1",
            "person_rgba": _rgb(rng, [0.1, 0.2, 0.2], [0.9, 0.5, 0.6]) + " 1",
            "sky_rgb1": _rgb(rng, [0.45, 0.6, 0.8], [0.7, 0.8, 0.95]),
        }
    else:
        colours = {
            "concrete_rgb": "0.6 0.6 0.58",
            "concrete_rgb2": "0.5 0.5 0.48",
            "rack_rgba": "0.85 0.6 0.05 1",
            "rod_rgba": "0.45 0.45 0.45 1",
            "mount_rgba": "0.2 0.2 0.2 1",
            "machine_rgba": "0.9 0.7 0.05 1",
            "person_rgba": "0.2 0.3 0.7 1",
            "sky_rgb1": "0.6 0.75 0.9",
        }
    cam = scenario.camera
    pos, ypr = np.array(cam.position_m), np.array([cam.yaw_deg, cam.pitch_deg, cam.roll_deg])
    if r.camera_jitter:
        pos = pos + rng.normal(0, cam.jitter_position_m, 3)
        ypr = ypr + rng.normal(0, cam.jitter_angle_deg, 3)
    d = scenario.distractors
    kinds = ["person"] * d.people + ["machine"] * d.machines + ["bucket"] * d.buckets
    return SceneVariation(
        sun_dir=tuple(float(v) for v in sun),
        sun_diffuse=float(diffuse),
        ambient=float(ambient),
        colours=colours,
        camera_position_m=tuple(float(v) for v in pos),
        camera_ypr_deg=tuple(float(v) for v in ypr),
        distractor_kinds=kinds,
    )


def camera_xyaxes(yaw_deg: float, pitch_deg: float, roll_deg: float) -> str:
    """MuJoCo ``xyaxes`` (image right, image up) of a camera looking at yaw/pitch/roll
    in its parent frame (x forward, y left, z up; pitch < 0 looks down)."""
    y, p, r = np.deg2rad([yaw_deg, pitch_deg, roll_deg])
    fwd = np.array([np.cos(p) * np.cos(y), np.cos(p) * np.sin(y), np.sin(p)])
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    right, up = np.cos(r) * right + np.sin(r) * up, -np.sin(r) * right + np.cos(r) * up
    return " ".join(f"{v:.6f}" for v in (*right, *up))


def _rack_geoms(dims: RackDimensions) -> str:
    """Frame tubes on the 12 cuboid edges, the rods, keypoint / rod-tip / laser sites."""
    X = dims.cuboid_points_rack()
    parts = []
    for k, (a, b) in enumerate(EDGES_B + EDGES_A + EDGES_C):
        p, q = X[a - 2], X[b - 2]
        parts.append(
            f'<geom name="frame_{k}" type="capsule" fromto="{_v(p)} {_v(q)}" '
            f'size="{FRAME_TUBE_RADIUS_M}" material="rack"/>'
        )
    tip_z = -dims.height_m - dims.rod_length_m
    for i, (x, y) in enumerate(dims.rod_offsets_rack()):
        parts.append(
            f'<geom name="rod_{i}" type="cylinder" fromto="{x:.4f} {y:.4f} 0 {x:.4f} {y:.4f} {tip_z:.4f}" '
            f'size="{dims.rod_diameter_m / 2:.4f}" material="rod"/>'
        )
        parts.append(f'<site name="rod_tip_{i}" pos="{x:.4f} {y:.4f} {tip_z:.4f}"/>')
    for i, p in enumerate(X):
        parts.append(f'<site name="kp_{i + 3}" pos="{_v(p)}"/>')
    for j, x in enumerate((-dims.length_m / 2, dims.length_m / 2)):
        parts.append(f'<site name="laser_{j}" pos="{x:.4f} 0 {-dims.height_m - 0.05:.4f}"/>')
    return "\n                ".join(parts)


def _v(p) -> str:
    return " ".join(f"{c:.4f}" for c in p)


def _formwork(hx: float, hy: float, z_top: float) -> str:
    t, h = 0.05, z_top / 2 + 0.15
    boxes = [
        (0, hy + t, hx + t, t),
        (0, -hy - t, hx + t, t),
        (hx + t, 0, t, hy + t),
        (-hx - t, 0, t, hy + t),
    ]
    return "\n      ".join(
        f'<geom name="formwork_{i}" type="box" pos="{x:.3f} {y:.3f} {h:.3f}" size="{sx:.3f} {sy:.3f} {h:.3f}" material="formwork"/>'
        for i, (x, y, sx, sy) in enumerate(boxes)
    )


def _distractors(kinds: list[str]) -> str:
    parts = []
    for i, kind in enumerate(kinds):
        if kind == "person":
            geoms = (
                f'<geom type="capsule" size="0.22 0.55" pos="0 0 0.8" material="person"/>'
                f'<geom type="sphere" size="0.13" pos="0 0 {PERSON_HEIGHT_M - 0.12}" rgba="0.85 0.65 0.5 1"/>'
                f'<geom type="cylinder" size="0.16 0.04" pos="0 0 {PERSON_HEIGHT_M}" rgba="0.95 0.85 0.1 1"/>'
            )
        elif kind == "machine":
            geoms = (
                '<geom type="box" size="2.0 1.2 0.9" pos="0 0 0.9" rgba="0.55 0.55 0.6 1"/>'
                '<geom type="box" size="0.8 0.7 0.7" pos="0.8 0 2.4" rgba="0.3 0.35 0.4 1"/>'
            )
        else:  # a concrete bucket hanging from a crane
            geoms = (
                '<geom type="cylinder" size="0.8 0.7" pos="0 0 3.2" rgba="0.35 0.3 0.25 1"/>'
                '<geom type="capsule" fromto="0 0 3.9 0 0 9" size="0.03" rgba="0.1 0.1 0.1 1"/>'
            )
        parts.append(f'<body name="distractor_{i}" mocap="true" pos="0 0 0">{geoms}</body>')
    return "\n    ".join(parts)


def _hoses(dims: RackDimensions, n: int, seed: int) -> str:
    """Hydraulic hoses along the rack (rack frame): from the rotator over the top face
    and down a corner, a few centimetres off the frame tubes, so they run parallel to
    its edges as real hoses do (massless: the rack's dynamics stay the same)."""
    rng = np.random.default_rng(seed)
    X = dims.cuboid_points_rack()
    top = X[X[:, 2] > X[:, 2].min() + 1e-6]
    parts = []
    for k in range(n):
        corner = top[int(rng.integers(len(top)))]
        off = rng.uniform(0.05, 0.1) * np.sign(corner[:2] + 1e-9)
        a = np.array([0.0, 0.0, 0.08])
        b = np.array([corner[0] - off[0], corner[1] - off[1], corner[2] + 0.06])
        c = np.array([b[0], b[1], X[:, 2].min() + rng.uniform(0.0, 0.1)])
        r = rng.uniform(0.012, 0.025)
        for i, (p, q) in enumerate(((a, b), (b, c))):
            parts.append(
                f'<geom name="hose_{k}_{i}" type="capsule" fromto="{_v(p)} {_v(q)}" size="{r:.4f}" material="hose" density="0"/>'
            )
    return "\n                ".join(parts)


def _look_world(scenario: Scenario, look) -> str:
    """The look's world additions: floodlights, a rebar mesh on the layer, scaffolding
    at the block's far edge, tie rods through the formwork, a second machine close by."""
    if look is None:
        return ""
    b = scenario.block
    parts = []
    for i, f in enumerate(look.lights.get("floods", [])):
        x, y, z = f["pos"]
        aim = np.array([(b.near_m + b.far_m) / 2 - x, -y, -z])
        p = f["power"]
        parts.append(
            f'<light name="flood_{i}" pos="{x:.2f} {y:.2f} {z:.2f}" dir="{_v(aim / np.linalg.norm(aim))}" '
            f'diffuse="{p:.2f} {p * 0.95:.2f} {p * 0.85:.2f}" cutoff="55" exponent="4" castshadow="false"/>'
        )
    x0, x1 = b.near_m - 0.8, b.far_m + 0.8
    if look.rebar:
        z = b.layer_m + 0.015
        for k, y in enumerate(np.arange(-b.half_width_m, b.half_width_m + 1e-6, 0.3)):
            parts.append(
                f'<geom name="rebar_x{k}" type="cylinder" fromto="{x0:.2f} {y:.2f} {z:.3f} {x1:.2f} {y:.2f} {z:.3f}" size="0.012" material="steel_bar"/>'
            )
        for k, x in enumerate(np.arange(x0, x1 + 1e-6, 0.3)):
            parts.append(
                f'<geom name="rebar_y{k}" type="cylinder" fromto="{x:.2f} {-b.half_width_m:.2f} {z + 0.024:.3f} {x:.2f} {b.half_width_m:.2f} {z + 0.024:.3f}" size="0.012" material="steel_bar"/>'
            )
    if look.scaffolding:
        xs = x1 + 1.8
        for k, y in enumerate(np.arange(-b.half_width_m - 1, b.half_width_m + 1.01, 1.5)):
            parts.append(
                f'<geom name="scaffold_v{k}" type="cylinder" fromto="{xs:.2f} {y:.2f} 0 {xs:.2f} {y:.2f} 6" size="0.025" material="scaffold"/>'
            )
        for k, z in enumerate((2.0, 4.0, 6.0)):
            parts.append(
                f'<geom name="scaffold_h{k}" type="cylinder" fromto="{xs:.2f} {-b.half_width_m - 1:.2f} {z} {xs:.2f} {b.half_width_m + 1:.2f} {z}" size="0.025" material="scaffold"/>'
            )
    if look.formwork_ties:  # tie rods through the formwork's top: short, straight, steel
        z = b.layer_m + 0.25
        for k, x in enumerate(np.arange(x0 + 0.3, x1, 0.6)):
            for j, y in enumerate((-b.half_width_m - 1.25, b.half_width_m + 1.25)):
                parts.append(
                    f'<geom name="tie_{k}_{j}" type="cylinder" fromto="{x:.2f} {y - 0.15:.2f} {z:.2f} {x:.2f} {y + 0.15:.2f} {z:.2f}" size="0.01" material="steel_bar"/>'
                )
    if look.near_machine:
        side = 1 if look.hose_seed % 2 else -1
        parts.append(
            f'<body name="near_machine" pos="{(b.near_m + b.far_m) / 2:.2f} {side * (b.half_width_m + 4):.2f} 0">'
            '<geom type="box" size="2.2 1.3 0.9" pos="0 0 0.9" material="machine"/>'
            '<geom type="box" size="0.8 0.7 0.8" pos="0.6 0 2.5" material="machine"/>'
            '<geom type="box" fromto="0.8 0 2.6 4.5 0 4.0" size="0.2 0.2" material="machine"/></body>'
        )
    return "\n    ".join(parts)


def build_mjcf(scenario: Scenario, variation: SceneVariation, look=None) -> str:
    """The MJCF text of one episode; ``look``: its ``sim.look.LookVariation`` (None: the
    plain look)."""
    dims = scenario.rack.dims()
    b = scenario.block
    cam = scenario.camera
    hx = (b.far_m - b.near_m) / 2 + 1.2
    hy = b.half_width_m + 1.2
    rack_drop = -RACK_DROP_M
    s = dims.ref_separation_m / 2
    z_ref = rack_drop + dims.ref_height_m
    mount_sites = "\n                ".join(
        f'<site name="kp_{i + 1}" pos="{x:.4f} 0 {z_ref:.4f}"/>' for i, x in enumerate((-s, s))
    )
    box_top, box_bottom = -0.05, rack_drop + 0.1
    lo, hi = scenario.machine.rotator_range_deg
    values = {
        "timestep": scenario.physics_timestep_s,
        "offwidth": max(cam.width, 640),
        "offheight": max(cam.height, 480),
        "ambient": f"{variation.ambient:.3f}",
        "sky_rgb2": "0.95 0.95 0.97",
        "ground_rgb": "0.42 0.38 0.33",
        "ground_rgb2": "0.32 0.3 0.27",
        "concrete_noise": "0.35",
        "lift_rgb": "0.55 0.55 0.53",
        "lift_rgb2": "0.5 0.5 0.48",
        "formwork_rgba": "0.45 0.3 0.15 1",
        "joint_damping": 2000.0,
        "sun_dir": _v(variation.sun_dir),
        "sun_rgb": " ".join(f"{variation.sun_diffuse:.3f}" for _ in range(3)),
        "sun_shadow": "true",
        "headlight_diffuse": "0.3 0.3 0.3",
        "paint_specular": "0.5",
        "paint_shininess": "0.5",
        "look_world": _look_world(scenario, look),
        "ground_texture": '<texture name="ground_tex" type="2d" builtin="flat" mark="random" '
        'random="0.4" rgb1="$ground_rgb" rgb2="$ground_rgb2" width="512" height="512"/>',
        "concrete_texture": '<texture name="concrete_tex" type="2d" builtin="flat" mark="random" '
        'random="$concrete_noise" rgb1="$concrete_rgb" rgb2="$concrete_rgb2" width="512" height="512"/>',
        "formwork_material": '<material name="formwork" rgba="$formwork_rgba"/>',
        "formwork_texture": "",
        "ground_z": 0.0,
        "block_x": (b.near_m + b.far_m) / 2,
        "block_y": 0.0,
        "lift_z": -b.previous_lift_m / 2,
        "lift_hz": b.previous_lift_m / 2 - 0.001,
        "layer_z": b.layer_m / 2,
        "layer_hz": b.layer_m / 2,
        "block_hx": hx,
        "block_hy": hy,
        "formwork": _formwork(hx, hy, b.layer_m),
        "overhead_pos": f"{(b.near_m + b.far_m) / 2:.3f} 0 {scenario.overhead.height_m:.3f}",
        "overhead_fovy": scenario.overhead.fovy_deg,
        "base_x": 0.0,
        "base_y": 0.0,
        "base_z": 0.0,
        "base_yaw": 0.0,
        "cab_x": CAB_OFFSET_M[0],
        "cab_y": CAB_OFFSET_M[1],
        "cam_pos": _v(variation.camera_position_m),
        "cam_xyaxes": camera_xyaxes(*variation.camera_ypr_deg),
        "cam_fovy": cam.fovy_deg if look is None else look.lens_warp().render_fovy_deg,
        "boom_foot_x": BOOM_FOOT_X_M,
        "boom_foot_z": BOOM_FOOT_Z_M,
        "boom_len": scenario.machine.boom_m,
        "stick_len": scenario.machine.stick_m,
        "mount_box_z": (box_top + box_bottom) / 2,
        "mount_box_hz": (box_top - box_bottom) / 2,
        "mount_half_width": s,
        "rack_drop": rack_drop,
        "rotator_min": np.deg2rad(lo),
        "rotator_max": np.deg2rad(hi),
        "rotator_z": 0.05,
        "rotator_hz": 0.05,
        "rack_geoms": _rack_geoms(dims)
        + ("" if look is None else "\n                " + _hoses(dims, look.hoses, look.hose_seed)),
        "mount_sites": mount_sites,
        "distractors": _distractors(variation.distractor_kinds),
        **variation.colours,
    }
    if look is not None:
        lt = look.lights
        values.update(
            look.colours,
            sun_dir=_v(lt["sun_dir"]),
            sun_rgb=_v(lt["sun_rgb"]),
            sun_shadow="true" if lt["shadow"] else "false",
            ambient=f"{lt['ambient']:.3f}",
            sky_rgb1=_v(lt["sky"]),
            sky_rgb2=_v(np.minimum(1.0, np.asarray(lt["sky"]) * 1.15 + 0.05)),
            headlight_diffuse=" ".join([f"{0.12 if look.light == 'night' else 0.3:.2f}"] * 3),
            paint_specular=f"{look.specular:.3f}",
            paint_shininess=f"{look.shininess:.3f}",
        )
        for name in look.textures:  # procedural or photo textures (sim.textures)
            values[f"{name}_texture"] = f'<texture name="{name}_tex" type="2d" file="{name}.png"/>'
        if "formwork" in look.textures:
            values["formwork_material"] = (
                '<material name="formwork" texture="formwork_tex" texrepeat="1 1" reflectance="0"/>'
            )
        pos = np.asarray(variation.camera_position_m) + look.mount_offset_m
        ypr = np.asarray(variation.camera_ypr_deg) + look.mount_offset_deg
        values.update(cam_pos=_v(pos), cam_xyaxes=camera_xyaxes(*ypr))
    template = Template((ASSETS / "vibrator_site.xml").read_text(encoding="utf-8"))
    # the texture strings hold placeholders of their own: substitute twice
    return Template(template.substitute(values)).substitute(values)
