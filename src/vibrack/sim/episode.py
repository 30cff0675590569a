"""One simulated episode: the machine working a pour block, seen by the cab camera.

``Episode(scenario, k).frames(n)`` yields :class:`SimFrame` records at the scenario's
fps: the rendered cab image, its labels (keypoints with visibility, box), the exact
rack angle (the rotator joint), the sensors exact and noisy, the joints, the rods and
the phase of the vibration cycle.  Everything random comes from one generator seeded
with (scenario seed, episode index), so the same seed gives the same output.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, replace

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede the import

from vibrack.errors import VibrackError  # noqa: E402


class RenderingUnavailable(VibrackError):
    """Headless OpenGL could not start."""


_GL_HELP = (
    "use MUJOCO_GL=egl with Mesa's EGL installed (Debian: apt-get install libegl1 libgl1-mesa-dri)"
)

try:
    import mujoco  # noqa: E402
except ModuleNotFoundError:
    raise
except (ImportError, AttributeError, OSError) as err:  # a GL backend that cannot load
    raise RenderingUnavailable(
        "rendering_unavailable",
        f"MuJoCo cannot load MUJOCO_GL={os.environ['MUJOCO_GL']} ({err}); {_GL_HELP}",
    ) from None
import numpy as np  # noqa: E402

from vibrack.angles import wrap_rack_angle_deg  # noqa: E402
from vibrack.sim.camera import CameraPose, camera_pose  # noqa: E402
from vibrack.sim.camera_effects import SKY_DEPTH_M, apply_camera  # noqa: E402
from vibrack.sim.controller import CycleTrajectory, JointPID, plan_block  # noqa: E402
from vibrack.sim.kinematics import JOINTS, Arm, pin_height_for_tip  # noqa: E402
from vibrack.sim.labels import FrameLabels, keypoints_world, label_rack, rod_tips_world  # noqa: E402
from vibrack.sim.look import LOOK_STREAM, LookVariation, draw_look, look_photos  # noqa: E402
from vibrack.sim.model import SceneVariation, build_mjcf, randomise  # noqa: E402
from vibrack.sim.scenario import Scenario  # noqa: E402
from vibrack.sim.sensors import SensorReading, read_sensors  # noqa: E402

#: where distractors of each kind wander (machine frame x, y ranges, metres)
DISTRACTOR_AREAS = {
    "person": ((1.5, 9.5), (-5.0, 5.0)),
    "machine": ((11.0, 17.0), (-9.0, 9.0)),
    "bucket": ((4.5, 9.0), (-4.5, 4.5)),
}


@dataclass
class SimFrame:
    """One recorded frame (angles in degrees, positions in metres, world frame)."""

    index: int
    sequence: str
    t_s: float
    phase: str
    insertion: int
    image: np.ndarray | None  # (H, W, 3) uint8 RGB
    labels: FrameLabels
    camera: CameraPose
    angle_deg: float
    sensors: SensorReading
    sensors_true: SensorReading
    joints_deg: dict[str, float]
    rods_world: np.ndarray
    overhead_image: np.ndarray | None = None
    look: dict | None = None  # the episode's drawn look (``sim.look``), None: plain


class Episode:
    """A seeded episode of the machine at the block.

    Args:
        scenario: the run's settings.
        index: episode number (part of the seed; names the sequence).
        render: False skips the renderer (labels without occlusion test).
    """

    def __init__(
        self, scenario: Scenario, index: int = 0, render: bool = True, overhead: bool = False
    ):
        self.scenario = scenario
        self.index = index
        self.sequence = f"seq{index:03d}"
        self.rng = np.random.default_rng([scenario.seed, index])
        self.variation: SceneVariation = randomise(scenario, self.rng)
        self.look: LookVariation | None = draw_look(scenario, index, look_photos(scenario))
        assets = {}
        if self.look is not None and self.look.textures:
            from vibrack.sim.textures import texture_assets

            assets = texture_assets(self.look.textures, self.look.texture_seed)
        self.model = mujoco.MjModel.from_xml_string(
            build_mjcf(scenario, self.variation, self.look), assets
        )
        self._camera_rng = np.random.default_rng([scenario.seed, index, LOOK_STREAM, 1])
        self._warp = self.look.lens_warp() if self.look is not None else None
        self._photo = None
        self.data = mujoco.MjData(self.model)
        self.dims = scenario.rack.dims()
        points = plan_block(scenario, self.rng)
        start = int(self.rng.integers(len(points)))  # episodes start at different points
        points = points[start:] + points[:start]
        self.planned_points = points
        arm = Arm(scenario.machine.boom_m, scenario.machine.stick_m)
        # start at travel height in the middle of the band, rack straight
        travel_tip = scenario.block.layer_m + scenario.vibration.travel_clearance_m
        mid = (scenario.block.near_m + scenario.block.far_m) / 2
        home_pin = np.array(
            [mid, 0.0, pin_height_for_tip(travel_tip, self.dims.height_m, self.dims.rod_length_m)]
        )
        q_home = arm.solve(home_pin, 0.0)
        self.trajectory = CycleTrajectory(scenario, points, q_home)
        self.pid = JointPID(self.model)
        _, q0 = self.trajectory.at(0.0)
        self.pid.set_joints(self.data, q0)
        mujoco.mj_forward(self.model, self.data)
        self._init_distractors()
        self.renderer = None
        self.overhead = overhead
        if render:
            w, h = self.image_size
            try:
                self.renderer = mujoco.Renderer(self.model, h, w)
            except Exception as err:  # noqa: BLE001 - any GL failure means the same to a user
                raise RenderingUnavailable(
                    "rendering_unavailable", f"cannot render headless ({err}); {_GL_HELP}"
                ) from None
        self.cycles = None
        if render and scenario.renderer == "cycles":
            from vibrack.sim.cycles import CyclesRenderer

            w, h = self.image_size
            v = self.variation
            self.cycles = CyclesRenderer(
                self.model, w, h, scenario.cycles_samples,
                light=None if self.look is None else self.look.lights,
                sun_dir=v.sun_dir, sun_strength=v.sun_diffuse,
                shininess=0.5 if self.look is None else self.look.shininess,
            )  # fmt: skip

    @property
    def image_size(self) -> tuple[int, int]:
        """(W, H) px of the cab camera's frames (the look's sensor, else the scenario's)."""
        if self.look is not None:
            return self.look.width, self.look.height
        return self.scenario.camera.width, self.scenario.camera.height

    # ------------------------------------------------------------- distractors
    def _init_distractors(self) -> None:
        kinds = self.variation.distractor_kinds
        self.d_kind = kinds
        self.d_mocap = np.array(
            [
                self.model.body_mocapid[self.model.body(f"distractor_{i}").id]
                for i in range(len(kinds))
            ],
            dtype=int,
        )
        lo, hi = self.scenario.distractors.speed_m_s
        self.d_speed = self.rng.uniform(lo, hi, len(kinds))
        self.d_pos = np.array([self._distractor_target(k) for k in kinds]).reshape(-1, 3)
        self.d_target = np.array([self._distractor_target(k) for k in kinds]).reshape(-1, 3)
        self._place_distractors()

    def _distractor_target(self, kind: str) -> np.ndarray:
        (x0, x1), (y0, y1) = DISTRACTOR_AREAS[kind]
        z = self.scenario.block.layer_m if kind == "person" and self.rng.random() < 0.5 else 0.0
        return np.array([self.rng.uniform(x0, x1), self.rng.uniform(y0, y1), z])

    def _move_distractors(self, dt: float) -> None:
        for i, kind in enumerate(self.d_kind):
            d = self.d_target[i] - self.d_pos[i]
            dist = np.linalg.norm(d[:2])
            step = self.d_speed[i] * dt
            if dist <= step:
                self.d_pos[i] = self.d_target[i]
                self.d_target[i] = self._distractor_target(kind)
            else:
                self.d_pos[i, :2] += d[:2] / dist * step
                self.d_pos[i, 2] = self.d_target[i, 2]
        self._place_distractors()

    def _place_distractors(self) -> None:
        if len(self.d_mocap):
            self.data.mocap_pos[self.d_mocap] = self.d_pos

    # ------------------------------------------------------------------ stepping
    def _advance_to(self, t_s: float) -> None:
        m, d = self.model, self.data
        dt = m.opt.timestep
        while d.time < t_s - 1e-9:
            _, q_ref = self.trajectory.at(d.time + dt)
            _, q_next = self.trajectory.at(d.time + 2 * dt)
            self.pid.control(m, d, q_ref, (q_next - q_ref) / dt, dt)
            mujoco.mj_step(m, d)
            self._move_distractors(dt)

    def frames(self, n_frames: int, start_s: float = 0.0) -> Iterator[SimFrame]:
        """Advance the simulation and yield ``n_frames`` frames at the scenario fps."""
        sc = self.scenario
        for k in range(n_frames):
            t = start_s + k / sc.fps
            self._advance_to(t)
            yield self._record(k, t)

    def _record(self, k: int, t: float) -> SimFrame:
        m, d, sc = self.model, self.data, self.scenario
        # mj_step leaves the kinematics one integration step behind qpos: bring sites,
        # cameras and lights up to the state the joints report
        mujoco.mj_forward(m, d)
        seg, _ = self.trajectory.at(t)
        W, H = self.image_size
        pose = camera_pose(m, d, "cab", W, H)
        image = depth = over = None
        if self.renderer is not None:
            self.renderer.update_scene(d, "cab")
            image = self.renderer.render()
            self.renderer.enable_depth_rendering()
            self.renderer.update_scene(d, "cab")
            depth = self.renderer.render()
            self.renderer.disable_depth_rendering()
            if self.overhead:
                self.renderer.update_scene(d, "overhead")
                over = self.renderer.render()
        if self.cycles is not None:  # the same state, path traced (MuJoCo's depth kept)
            image = self.cycles.render(d, pose)
        kp = keypoints_world(m, d)
        tips = rod_tips_world(m, d, 2 * self.dims.rods_per_row)
        tops = tips + np.array([0.0, 0.0, self.dims.rod_length_m + self.dims.height_m])
        labels = label_rack(pose, kp, np.vstack([tips, tops]), depth)
        if self.look is not None:
            pose, labels, image = self._through_camera(
                pose, kp, np.vstack([tips, tops]), labels, image, depth, seg.phase
            )
        q = self.pid.joints(d)
        return SimFrame(
            index=k,
            sequence=self.sequence,
            t_s=round(t, 6),
            phase=seg.phase,
            insertion=seg.insertion,
            image=image,
            labels=labels,
            camera=pose,
            angle_deg=float(wrap_rack_angle_deg(np.rad2deg(q[4]))),
            sensors=read_sensors(m, d, 0.0, sc.noise, self.rng),
            sensors_true=read_sensors(m, d, 0.0),
            joints_deg={n: float(np.rad2deg(v)) for n, v in zip(JOINTS, q, strict=True)},
            rods_world=tips,
            overhead_image=over,
            look=None if self.look is None else self.look.to_record(),
        )

    def _through_camera(self, render_pose, kp, extent, render_labels, image, depth, phase):
        """The look's camera (``sim.look``): the pinhole render seen through the lens and
        the site camera's effects; labels projected through the lens from 3-D, occlusion
        kept from the render."""
        look = self.look
        pose = replace(render_pose, intrinsics=look.intrinsics, lens=look.camera.lens)
        labels = label_rack(pose, kp, extent, None)
        v_render = render_labels.keypoints_2d[:, 2]
        v = labels.keypoints_2d[:, 2]
        labels.keypoints_2d[:, 2] = np.where(v == 0, 0, np.where(v_render == 1, 1, 2))
        if image is not None:
            if look.photo is not None and depth is not None:
                image = self._with_photo(image, depth)
            image = self._warp.apply(image)
            hazy = look.camera.haze_per_m > 0 and depth is not None  # depth only feeds haze
            depth_out = self._warp.apply(depth) if hazy else None
            image = apply_camera(
                image, depth_out, look.camera, phase == "vibrate", self._camera_rng
            )
        return pose, labels, image

    def _with_photo(self, image, depth):
        """The real photograph where the render sees sky (beyond ``SKY_DEPTH_M``)."""
        if self._photo is None:
            import cv2

            photo = cv2.imread(self.look.photo, cv2.IMREAD_COLOR)
            if photo is None:
                raise VibrackError("invalid_input", f"cannot read photo {self.look.photo}")
            h, w = image.shape[:2]
            s = max(w / photo.shape[1], h / photo.shape[0])
            photo = cv2.resize(
                photo, (int(np.ceil(photo.shape[1] * s)), int(np.ceil(photo.shape[0] * s)))
            )
            self._photo = cv2.cvtColor(photo[:h, :w], cv2.COLOR_BGR2RGB)
        sky = (depth > SKY_DEPTH_M)[..., None]
        return np.where(sky, self._photo, image)

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
        if getattr(self, "cycles", None) is not None:
            self.cycles.close()
            self.cycles = None
