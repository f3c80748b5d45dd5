"""MuJoCo scene of a generated field: soil texture, low-poly plant meshes, camera rig, rendering."""
from __future__ import annotations

import math
import os

import cv2
import numpy as np

from .camera import CameraParams
from .field import Field

SIZE_CLASSES = 5  # plant meshes are shared: leaf count × size class prototypes
YAW_BINS = 12  # plant orientations share meshes in 30° steps


def soil_texture(color: tuple, roughness: float, seed: int, size: int = 512) -> bytes:
    """PNG bytes of a tileable-looking soil texture: multi-scale noise, clods and pale stones."""
    rng = np.random.default_rng(seed + 991)
    base = np.zeros((size, size), np.float32)
    for scale, weight in ((4, 0.5), (16, 0.3), (64, 0.2), (size, 0.25)):
        n = rng.normal(0, 1, (scale, scale)).astype(np.float32)
        base += weight * cv2.resize(n, (size, size), interpolation=cv2.INTER_CUBIC)
    base = base / (np.abs(base).max() + 1e-6)
    img = np.array(color, np.float32)[None, None, :] * (1 + 0.35 * roughness * base[..., None])
    n_stones = int(2500 * roughness)
    mean = np.array(color, np.float32)
    for _ in range(n_stones):
        c = (int(rng.integers(0, size)), int(rng.integers(0, size)))
        ax = (int(rng.integers(1, 4)), int(rng.integers(1, 3)))
        shade = mean * float(rng.uniform(0.7, 1.45))
        shade = tuple(float(v) for v in np.clip(shade[::1], 0, 1))
        cv2.ellipse(img, c, ax, float(rng.uniform(0, 180)), 0, 360, shade, -1)
    img = cv2.GaussianBlur(img, (3, 3), 0)
    bgr = (np.clip(img, 0, 1)[..., ::-1] * 255).astype(np.uint8)
    return cv2.imencode(".png", bgr)[1].tobytes()


def plant_mesh(leaves: int, length: float, height: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N,3) and double-sided faces (M,3) of a rosette of cupped, upright leaves."""
    rng = np.random.default_rng(seed)
    verts, faces = [], []
    for k in range(leaves):
        phi = 2 * math.pi * k / leaves + rng.uniform(-0.3, 0.3)
        elev = math.atan2(height, length * 0.8) + rng.uniform(-0.15, 0.15)
        L = length * rng.uniform(0.8, 1.15)
        w = 0.45 * L
        d = np.array([math.cos(phi) * math.cos(elev), math.sin(phi) * math.cos(elev), math.sin(elev)])
        side = np.array([-math.sin(phi), math.cos(phi), 0.0])
        up = np.cross(side, d)
        base = len(verts)
        pts = [np.zeros(3), 0.45 * L * d + 0.5 * w * side - 0.05 * L * up, 0.45 * L * d + 0.08 * L * up,
               0.45 * L * d - 0.5 * w * side - 0.05 * L * up, L * d - 0.1 * L * up * 0.5,
               0.75 * L * d + 0.35 * w * side, 0.75 * L * d - 0.35 * w * side]
        verts += [p + np.array([0, 0, 0.004]) for p in pts]
        tris = [(0, 1, 2), (0, 2, 3), (1, 5, 2), (2, 6, 3), (5, 4, 2), (2, 4, 6)]
        for a, b, c in tris:
            faces.append((base + a, base + b, base + c))
            faces.append((base + a, base + c, base + b))
    return np.array(verts), np.array(faces)


def project_shadow(verts: np.ndarray, light_dir: np.ndarray, lift: float = 0.0015) -> np.ndarray:
    """Vertices cast along the light direction onto the ground plane (a flat, sharp shadow)."""
    d = light_dir / np.linalg.norm(light_dir)
    t = verts[:, 2] / max(1e-6, -d[2])
    out = verts + t[:, None] * d[None, :]
    out[:, 2] = lift
    return out


def _rot_z(verts: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return verts @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]])


def _fmt(a: np.ndarray) -> str:
    return " ".join(f"{v:.4f}" for v in np.asarray(a).ravel())


def build_mjcf(fld: Field, cam: CameraParams) -> tuple[str, dict[str, bytes]]:
    """MJCF text and in-memory assets for the field."""
    p = fld.params
    assets = {"soil.png": soil_texture(p.soil_color, p.soil_roughness, p.seed)}
    mesh_xml, geoms = [], []
    protos: dict[tuple, str] = {}
    sizes = np.linspace(0.6, 1.4, SIZE_CLASSES)
    rng = np.random.default_rng(p.seed + 7)
    ld = np.array(p.light_direction, float)
    ld = ld / np.linalg.norm(ld)
    shadow_rgb = np.array(p.soil_color) * (1 - 0.6 * p.light_intensity)
    for plant in fld.plants:
        rel = plant.height / p.plant_height if not plant.weed else 0.4
        cls = int(np.argmin(np.abs(sizes - rel)))
        ybin = int(round(plant.yaw / (2 * math.pi) * YAW_BINS)) % YAW_BINS
        key = (plant.leaves, cls, plant.weed, ybin)
        if key not in protos:
            name = f"plant_{plant.leaves}_{cls}_{'w' if plant.weed else 'c'}_{ybin}"
            length = (p.leaf_length if not plant.weed else p.leaf_length * 0.35) * sizes[cls]
            height = (p.plant_height if not plant.weed else 0.015) * sizes[cls]
            v, f = plant_mesh(plant.leaves, length, height, seed=plant.leaves * 31 + cls * 7 + plant.weed)
            v = _rot_z(v, 2 * math.pi * ybin / YAW_BINS)
            faces = " ".join(str(x) for x in f.ravel())
            mesh_xml.append(f'<mesh name="{name}" inertia="shell" vertex="{_fmt(v)}" face="{faces}"/>')
            if p.shadows:
                mesh_xml.append(f'<mesh name="{name}_s" inertia="shell" vertex="{_fmt(project_shadow(v, ld))}" '
                                f'face="{faces}"/>')
            protos[key] = name
        g = rng.uniform(-0.06, 0.06)
        lc = p.leaf_color
        rgba = (tuple(min(1.0, max(0.0, c + g * k)) for c, k in zip(lc, (1.0, 1.5, 0.5))) if not plant.weed
                else (0.35 + g, 0.50 + g, 0.18))
        geoms.append(f'<geom type="mesh" mesh="{protos[key]}" pos="{plant.x:.4f} {plant.y:.4f} 0" '
                     f'rgba="{rgba[0]:.3f} {rgba[1]:.3f} {rgba[2]:.3f} 1" '
                     f'material="leaf" contype="0" conaffinity="0" group="1"/>')
        if p.shadows:
            geoms.append(f'<geom type="mesh" mesh="{protos[key]}_s" pos="{plant.x:.4f} {plant.y:.4f} 0" '
                         f'rgba="{_fmt(shadow_rgb)} 1" material="shade" contype="0" conaffinity="0" group="1"/>')
    diffuse = p.light_intensity
    ambient = 0.25 + 0.3 * (1 - p.light_intensity)
    centre_x = (p.row_length + p.row_extension) / 2
    xml = f"""
<mujoco model="croprow_field">
  <compiler angle="degree"/>
  <option timestep="0.01"/>
  <visual>
    <global offwidth="{max(cam.width, 640)}" offheight="{max(cam.height, 480)}" fovy="{cam.vfov_deg}"/>
    <headlight ambient="{ambient:.3f} {ambient:.3f} {ambient:.3f}" diffuse="0.15 0.15 0.15" specular="0 0 0"/>
    <quality shadowsize="0"/>
    <map znear="0.05" zfar="60" haze="0.15"/>
    <rgba haze="0.75 0.80 0.88 1" fog="0.75 0.80 0.88 1"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.62 0.72 0.86" rgb2="0.93 0.94 0.96" width="64" height="64"/>
    <texture name="soil" type="2d" file="soil.png"/>
    <material name="soil" texture="soil" texrepeat="30 30" specular="0" shininess="0" reflectance="0"/>
    <material name="leaf" specular="0.05" shininess="0.1"/>
    <material name="shade" specular="0" shininess="0" emission="0"/>
    {''.join(mesh_xml)}
  </asset>
  <worldbody>
    <light directional="true" castshadow="false" pos="{centre_x} 0 10"
           dir="{_fmt(ld)}" diffuse="{diffuse:.3f} {diffuse:.3f} {diffuse * 0.95:.3f}" specular="0 0 0"/>
    <geom name="ground" type="plane" size="30 30 0.1" pos="{centre_x} 0 0" material="soil"/>
    {''.join(geoms)}
    <body name="camera_rig" mocap="true">
      <camera name="d435i" fovy="{cam.vfov_deg}"/>
    </body>
    <body name="husky" mocap="true">
      <geom type="box" size="0.495 0.335 0.12" pos="0 0 0.25" rgba="0.9 0.75 0.1 1" contype="0" conaffinity="0" group="2"/>
    </body>
  </worldbody>
</mujoco>
"""
    return xml, assets


class FieldRenderer:
    """Renders the camera view of a field for given camera poses (headless with MUJOCO_GL=egl)."""

    def __init__(self, fld: Field, cam: CameraParams) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco

        self._mj = mujoco
        xml, assets = build_mjcf(fld, cam)
        self.model = mujoco.MjModel.from_xml_string(xml, assets)
        self.data = mujoco.MjData(self.model)
        self.cam = cam
        self.renderer = mujoco.Renderer(self.model, cam.height, cam.width)
        self._rig = self.model.body("camera_rig").mocapid[0]
        self._husky = self.model.body("husky").mocapid[0]
        self.options = mujoco.MjvOption()
        self.options.geomgroup[2] = 0  # the robot body is not in its own camera view
        self.triangles = int(self.model.mesh_facenum.sum())
        # view culling: plant geoms (group 1) outside the camera's horizontal wedge get alpha 0,
        # which MuJoCo leaves out of the scene (software rendering pays per triangle)
        self._plants = np.nonzero(self.model.geom_group == 1)[0]
        self._plant_xy = self.model.geom_pos[self._plants, :2].copy()
        self._plant_alpha = self.model.geom_rgba[self._plants, 3].copy()
        self._half_fov = math.radians(cam.hfov_deg) / 2
        self.max_distance = 12.0  # m; farther plants cover few pixels near the top edge

    def render(self, pos: np.ndarray, r_world_optical: np.ndarray, robot_xy_yaw=None) -> np.ndarray:
        """RGB uint8 (H, W, 3) seen from an optical-frame pose."""
        self._pose(pos, r_world_optical, robot_xy_yaw)
        return self.renderer.render().copy()

    def render_depth(self, pos: np.ndarray, r_world_optical: np.ndarray, robot_xy_yaw=None) -> np.ndarray:
        """Metric z-depth (m, float32 H×W, along the optical axis) in the colour camera's pixels: what
        the D435i's depth aligned to colour measures before noise (see ``d435i.depth_image``)."""
        self._pose(pos, r_world_optical, robot_xy_yaw)
        self.renderer.enable_depth_rendering()
        try:
            return self.renderer.render().copy()
        finally:
            self.renderer.disable_depth_rendering()

    def _pose(self, pos: np.ndarray, r_world_optical: np.ndarray, robot_xy_yaw) -> None:
        mj = self._mj
        r_mj = r_world_optical @ np.diag([1.0, -1.0, -1.0])  # MuJoCo cameras look along −z, y up
        quat = np.zeros(4)
        mj.mju_mat2Quat(quat, r_mj.ravel())
        self.data.mocap_pos[self._rig] = pos
        self.data.mocap_quat[self._rig] = quat
        self._cull(pos, r_world_optical[:, 2])
        if robot_xy_yaw is not None:
            x, y, yaw = robot_xy_yaw
            self.data.mocap_pos[self._husky] = (x, y, 0)
            self.data.mocap_quat[self._husky] = (math.cos(yaw / 2), 0, 0, math.sin(yaw / 2))
        mj.mj_kinematics(self.model, self.data)
        mj.mj_camlight(self.model, self.data)
        self.renderer.update_scene(self.data, camera="d435i", scene_option=self.options)

    def _cull(self, pos: np.ndarray, optical_axis: np.ndarray) -> None:
        fwd = optical_axis[:2] / max(1e-9, float(np.linalg.norm(optical_axis[:2])))
        rel = self._plant_xy - pos[:2]
        depth = rel @ fwd
        lateral = np.abs(rel @ np.array([-fwd[1], fwd[0]]))
        visible = (depth > 0.1) & (depth < self.max_distance) & (lateral < depth * math.tan(self._half_fov) + 0.6)
        self.model.geom_rgba[self._plants, 3] = np.where(visible, self._plant_alpha, 0.0)

    def close(self) -> None:
        self.renderer.close()
