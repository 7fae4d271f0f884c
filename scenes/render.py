"""Rendering a SceneSpec into a Frame: pyrender on OSMesa, one renderer per process."""

from __future__ import annotations

import atexit
import math
from functools import lru_cache

import cv2
import numpy as np
import trimesh
from numpy.typing import NDArray

from scenes.frame import Frame, with_derived
from scenes.gl import load_pyrender, open_renderer
from scenes.meshes import (
    ORDNANCE_PRESETS,
    Heightfield,
    ordnance_mesh,
    rock_mesh,
    stick_mesh,
    terrain_mesh,
)
from scenes.rig import VehicleRig, build_rig
from scenes.spec import ObjectSpec, SceneSpec, substream
from scenes.textures import GRAVEL_TILE_M, dot_texture, gravel_texture

#: Relative depth jump between 4-neighbours that counts as an occluding contour. The
#: flat ground at the top of the default view changes by about 3.5% per row.
DEPTH_JUMP = 0.10
#: Number of gravel tile variants; each scene draws one, rotated and offset. One: a
#: second would be re-uploaded to the GL context whenever consecutive frames differ.
GRAVEL_VARIANTS = 1
#: Instance id shared by all scattered clutter rocks (merged into one mesh: drawing
#: hundreds of nodes is what makes pyrender slow).
CLUTTER_ID = 1000

_TERRAIN_ID = 1
_renderer = None
_renderer_size: tuple[int, int] | None = None
#: Number of frames this process has rendered (the cache tests count renders).
RENDER_COUNT = 0


def _get_renderer(width: int, height: int):
    global _renderer, _renderer_size
    if _renderer is None or _renderer_size != (width, height):
        if _renderer is not None:
            _renderer.delete()
        else:
            atexit.register(_release_renderer)
        _renderer = open_renderer(width, height)
        _renderer_size = (width, height)
    return _renderer


def _release_renderer() -> None:
    # Free the GL context before the interpreter tears PyOpenGL down (otherwise PyOpenGL
    # prints noise about missing array handlers at exit).
    global _renderer
    if _renderer is not None:
        _renderer.delete()
        _renderer = None


@lru_cache(maxsize=8)
def _texture(kind: str, variant: int, dot_radius: float = 0.0, label: bool = False):
    """pyrender Texture objects, cached so that the GL upload happens once per process."""
    pyrender = load_pyrender()
    if kind == "gravel":
        image = gravel_texture(variant)
    else:
        albedo, lab = dot_texture(dot_radius, variant=variant)
        image = np.repeat(lab[..., None], 3, axis=2) if label else albedo
    return pyrender.Texture(source=image, source_channels="RGB")


def _material(pyrender, colour=(1.0, 1.0, 1.0), texture=None, roughness=1.0):
    return pyrender.MetallicRoughnessMaterial(
        baseColorFactor=(*colour, 1.0), baseColorTexture=texture, metallicFactor=0.0,
        roughnessFactor=roughness, doubleSided=True)


def _linear_colours(mesh) -> NDArray[np.float32]:
    """A mesh's sRGB vertex colours as linear RGBA multipliers."""
    rgba = mesh.visual.vertex_colors.astype(np.float32) / 255.0
    rgba[:, :3] **= 2.2
    return rgba


def _primitive(pyrender, mesh, material, gain=None):
    """A pyrender primitive; ``gain`` is (N,) grey or (N, 4) RGBA vertex multipliers."""
    colours = None
    if gain is not None:
        gain = np.asarray(gain, np.float32)
        colours = gain if gain.ndim == 2 else np.concatenate(
            [np.repeat(gain[:, None], 3, 1), np.ones((len(gain), 1))], 1)
    return pyrender.Primitive(
        positions=mesh.vertices.astype(np.float32),
        normals=mesh.vertex_normals.astype(np.float32),
        texcoord_0=getattr(mesh.visual, "uv", None),
        color_0=None if colours is None else colours.astype(np.float32),
        indices=mesh.faces.astype(np.uint32), material=material)


class _Placed:
    """An object's world pose and geometry, computed once from its spec."""

    def __init__(self, obj: ObjectSpec, index: int, height: Heightfield, rig: VehicleRig,
                 rng: np.random.Generator):
        self.spec, self.id = obj, index
        cam_h = rig.left_pose[2, 3]
        axis_height = (0.5 - obj.buried) * obj.diameter
        bearing, az = math.radians(obj.bearing_deg), math.radians(obj.bearing_deg + obj.yaw_deg)
        z_c = 0.0
        for _ in range(4):  # the range is to the centre, which rests on the relief
            horiz2 = obj.range_m**2 - (cam_h - z_c - axis_height) ** 2
            if horiz2 <= 0:
                raise ValueError(f"object {index} ({obj.kind}): range_m={obj.range_m} is "
                                 "closer than the ground below the camera")
            d_h = math.sqrt(horiz2)
            x, y = d_h * math.sin(bearing), d_h * math.cos(bearing)
            z_c = float(height(x, y))
        centre = np.array([x, y, z_c + axis_height])
        direction = np.array([math.sin(az), math.cos(az), 0.0])
        ends = centre[:2] + np.outer([-0.5, 0.5], direction[:2] * obj.length)
        dz = float(height(*ends[1]) - height(*ends[0]))  # follow the ground's slope
        axis = direction * obj.length + np.array([0.0, 0.0, dz])
        axis /= np.linalg.norm(axis)
        side = np.cross([0.0, 0.0, 1.0], axis)
        side /= np.linalg.norm(side)
        up = np.cross(axis, side)
        self.pose = np.eye(4)
        self.pose[:3, :3] = np.stack([axis, side, up], 1)
        self.pose[:3, 3] = centre
        self.axis_world = np.stack([centre - axis * obj.length / 2,
                                    centre + axis * obj.length / 2])
        self.mesh = self._mesh(rng)
        self.colour, self.roughness = self._look(rng)
        uv = rig.project(centre[None])[0]
        cam = rig.camera
        if not (np.isfinite(uv).all() and 0 <= uv[0] < cam.width and 0 <= uv[1] < cam.height):
            raise ValueError(f"object {index} ({obj.kind}) at range_m={obj.range_m}, "
                             f"bearing_deg={obj.bearing_deg} is outside the view "
                             f"(centre projects to u={uv[0]:.0f}, v={uv[1]:.0f})")

    def _mesh(self, rng):
        o = self.spec
        if o.kind == "ordnance":
            preset = ORDNANCE_PRESETS.get(o.preset)
            if preset is None:
                raise ValueError(f"Unknown ordnance `preset` {o.preset!r}; choose one of "
                                 f"{sorted(ORDNANCE_PRESETS)}")
            return ordnance_mesh(preset, o.length, o.diameter)
        if o.kind == "stick":
            return stick_mesh(o.length, o.diameter)
        mesh = rock_mesh(rng, o.length, o.diameter,
                         elongation=3.0 if o.kind == "elongated_rock" else 1.3)
        mesh.apply_translation((0, 0, -0.5 * o.diameter))  # centre, like the others
        return mesh

    def _look(self, rng):
        # Colours as one would pick them (sRGB), converted to the linear albedo the
        # shader expects.
        kind = self.spec.kind
        if kind == "ordnance":  # olive drab paint, a little sheen
            srgb, rough = np.array([0.27, 0.29, 0.20]) * rng.uniform(0.85, 1.15), 0.75
        elif kind == "stick":
            srgb, rough = np.array([0.45, 0.34, 0.22]) * rng.uniform(0.8, 1.2), 0.9
        else:
            srgb, rough = rng.normal(0.5, 0.08) * np.array([1.0, 0.95, 0.86]), 0.95
        return tuple(np.clip(srgb, 0, 1) ** 2.2), rough

    def record(self, rig: VehicleRig, instance: NDArray) -> dict:
        o = self.spec
        return {
            "id": self.id, "kind": o.kind, "preset": o.preset, "length": o.length,
            "diameter": o.diameter, "range_m": float(np.linalg.norm(
                self.pose[:3, 3] - rig.left_pose[:3, 3])),
            "bearing_deg": o.bearing_deg, "yaw_deg": o.yaw_deg, "buried": o.buried,
            "pose": self.pose.round(6).tolist(),
            "axis_world": self.axis_world.round(6).tolist(),
            "axis_px": rig.project(self.axis_world).round(3).tolist(),
            "pixels": int(np.count_nonzero(instance == self.id)),
        }


def _scatter_rocks(spec: SceneSpec, rig: VehicleRig) -> list[ObjectSpec]:
    """Clutter: rocks of 5-40 cm placed uniformly over the view, from the seed."""
    rng = substream(spec.seed, "rocks")
    rocks = []
    cam = rig.camera
    half_fov = math.degrees(math.atan(cam.width / 2 / cam.fx))
    for _ in range(spec.rocks):
        size = float(np.exp(rng.uniform(np.log(0.05), np.log(0.4))))
        kind = "elongated_rock" if rng.random() < 0.25 else "rock"
        for _attempt in range(20):
            r = float(rng.uniform(3.0, 30.0))
            b = float(rng.uniform(-0.9, 0.9) * half_fov)
            if _ground_pixel(rig, r, b) is not None:
                break
        else:
            continue  # no place in view for this rock (a very narrow rig): leave it out
        rocks.append(ObjectSpec(kind, size, size * float(rng.uniform(0.4, 0.8)), r, b,
                                float(rng.uniform(0, 180))))
    return rocks


def _ground_pixel(rig: VehicleRig, range_m: float, bearing_deg: float):
    h = rig.left_pose[2, 3]
    if range_m <= h:
        return None
    d = math.sqrt(range_m**2 - h**2)
    b = math.radians(bearing_deg)
    uv = rig.project(np.array([[d * math.sin(b), d * math.cos(b), 0.0]]))[0]
    cam = rig.camera
    ok = np.isfinite(uv).all() and 2 <= uv[0] < cam.width - 2 and 2 <= uv[1] < cam.height - 2
    return uv if ok else None


def _grey(rgb: NDArray[np.uint8]) -> NDArray[np.float32]:
    """Linear luminance in [0, 1] of the renderer's gamma-encoded output."""
    lin = (rgb.astype(np.float32) / 255.0) ** 2.2
    return (lin @ np.array([0.2126, 0.7152, 0.0722], np.float32)).astype(np.float32)


def _noisy(image: NDArray[np.float32], range_m: NDArray, spec: SceneSpec,
           stream: str) -> NDArray[np.float32]:
    n = spec.noise
    out = image
    if n.blur_sigma > 0:
        out = cv2.GaussianBlur(out, (0, 0), n.blur_sigma, borderType=cv2.BORDER_REPLICATE)
    rng = substream(spec.seed, stream)
    sd = np.full(out.shape, n.sensor_sd, np.float64)
    if n.range_sd > 0:
        with np.errstate(divide="ignore", invalid="ignore"):
            extra = np.where(np.isfinite(range_m) & (range_m > 0), n.range_sd / range_m, 0.0)
        sd = np.sqrt(sd**2 + extra**2)
    out = out + (sd * rng.standard_normal(out.shape)).astype(np.float32)
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def _boundaries(labels: NDArray, depth: NDArray) -> NDArray[np.bool_]:
    """Pixels on the nearer side of a label change or a depth jump between 4-neighbours."""
    z = np.where(np.isfinite(depth), depth, np.inf)
    out = np.zeros(labels.shape, bool)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        la, lb, za, zb = labels[tuple(a)], labels[tuple(b)], z[tuple(a)], z[tuple(b)]
        with np.errstate(invalid="ignore"):
            jump = np.abs(za - zb) > DEPTH_JUMP * np.minimum(za, zb)
        change = (la != lb) | jump
        out[tuple(a)] |= change & (za <= zb)
        out[tuple(b)] |= change & (zb < za)
    return out


def render(spec: SceneSpec) -> Frame:
    """Render ``spec``: left and right images, depth, range, disparity, masks, edges.

    Raises
    ------
    ValueError
        For an object that is outside the view or closer than the ground allows, or an
        unknown ordnance preset.
    scenes.gl.RenderUnavailable
        When no off-screen GL context can be opened.
    """
    global RENDER_COUNT
    pyrender = load_pyrender()
    rig = build_rig(spec.rig)
    cam = rig.camera
    relief = Heightfield(substream(spec.seed, "relief"),
                         spec.warp if spec.texture == "dots" else spec.relief)
    look_rng = substream(spec.seed, "looks")
    placed = [_Placed(o, i + 2, relief, rig, look_rng) for i, o in enumerate(spec.objects)]
    clutter = [_Placed(o, CLUTTER_ID, relief, rig, look_rng)
               for o in _scatter_rocks(spec, rig)]

    uv_rng = substream(spec.seed, "uv")
    variant = int(uv_rng.integers(GRAVEL_VARIANTS))
    tile = GRAVEL_TILE_M if spec.texture == "gravel" else 2.0
    terrain = terrain_mesh(relief, y_max=400.0, uv_scale=tile,
                           uv_angle=float(uv_rng.uniform(0, 2 * np.pi)),
                           uv_offset=uv_rng.uniform(0, 1, 2),
                           albedo_field=Heightfield(substream(spec.seed, "albedo"), 1.0,
                                                    wavelengths=(15.0, 60.0))
                           if spec.texture == "gravel" else None)
    gain = terrain.metadata.get("vertex_gain")
    if spec.texture == "gravel":
        ground_tex = _texture("gravel", variant)
    else:
        ground_tex = _texture("dots", 0, spec.dot_radius)

    scene = pyrender.Scene(bg_color=(0.75, 0.78, 0.82, 1.0), ambient_light=(0.2,) * 3)
    terrain_node = scene.add(pyrender.Mesh([_primitive(pyrender, terrain,
                                                       _material(pyrender, texture=ground_tex),
                                                       gain)]))
    seg_map = {terrain_node: (_TERRAIN_ID, 0, 0)}
    for p in placed:
        mesh = pyrender.Mesh.from_trimesh(p.mesh, material=_material(pyrender, p.colour,
                                                                     roughness=p.roughness))
        node = scene.add(mesh, pose=p.pose)
        seg_map[node] = (p.id % 256, p.id // 256, 0)
    if clutter:
        rocks = []
        for p in clutter:
            m = p.mesh.copy()
            m.apply_transform(p.pose)
            m.visual = trimesh.visual.ColorVisuals(
                m, vertex_colors=np.tile([*(np.array(p.colour) ** (1 / 2.2) * 255), 255],
                                         (len(m.vertices), 1)).astype(np.uint8))
            rocks.append(m)
        merged = trimesh.util.concatenate(rocks)
        node = scene.add(pyrender.Mesh([_primitive(
            pyrender, merged, _material(pyrender, roughness=0.95), _linear_colours(merged))]))
        seg_map[node] = (CLUTTER_ID % 256, CLUTTER_ID // 256, 0)
    sun_rng = substream(spec.seed, "sun")
    elev, azim = math.radians(sun_rng.uniform(35, 65)), sun_rng.uniform(0, 2 * np.pi)
    sun_dir = -np.array([math.cos(elev) * math.sin(azim), math.cos(elev) * math.cos(azim),
                         math.sin(elev)])  # the direction the light travels
    z = sun_dir
    x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.999 else np.array([1.0, 0, 0])
    x /= np.linalg.norm(x)
    light_pose = np.eye(4)
    light_pose[:3, :3] = np.stack([x, np.cross(z, x), -z], 1)  # pyrender lights look down -z
    scene.add(pyrender.DirectionalLight(intensity=3.0), pose=light_pose)
    # Sky light from straight above: sides turned from the sun still shade with their
    # normal, as under a real sky, instead of going flat under ambient light alone.
    scene.add(pyrender.DirectionalLight(intensity=1.2), pose=np.eye(4))

    znear, zfar = 0.5, 500.0  # depth resolution at 30 m: 1e-4 m
    camera = pyrender.IntrinsicsCamera(cam.fx, cam.fy, cam.cx + 0.5, cam.cy + 0.5,
                                       znear=znear, zfar=zfar)
    cam_node = scene.add(camera, pose=rig.gl_pose())
    r = _get_renderer(cam.width, cam.height)
    left_rgb, depth_l = r.render(scene)
    seg, _ = r.render(scene, pyrender.RenderFlags.SEG, seg_map)
    scene.set_pose(cam_node, rig.gl_pose(right=True))
    right_rgb, depth_r = r.render(scene)
    albedo_labels = None
    if spec.texture == "dots":
        terrain_node.mesh.primitives[0].material = _material(
            pyrender, texture=_texture("dots", 0, spec.dot_radius, label=True))
        scene.set_pose(cam_node, rig.gl_pose())
        for node in list(scene.mesh_nodes):
            if node is not terrain_node:
                scene.remove_node(node)
        label_rgb, _ = r.render(scene, pyrender.RenderFlags.FLAT)
        albedo_labels = label_rgb[..., 0] > 127
    RENDER_COUNT += 1

    depth = np.where(depth_l > 0, depth_l, np.nan).astype(np.float32)
    rig_dict = {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy, "width": cam.width,
                "height": cam.height, "baseline": rig.stereo.baseline,
                "left_pose": rig.left_pose.tolist(), "right_pose": rig.right_pose.tolist()}
    derived = with_derived({"depth": depth}, rig_dict)
    range_m, disparity = derived["range"], derived["disparity"]
    instance = (seg[..., 0].astype(np.int16) + 256 * seg[..., 1].astype(np.int16))
    instance[~np.isfinite(depth)] = 0
    valid = _visible_in_right(depth, disparity, depth_r)
    edges_occ = _boundaries(instance, depth)
    edges_alb = np.zeros(depth.shape, bool)
    if albedo_labels is not None:
        on_plane = instance == _TERRAIN_ID
        edges_alb = _boundaries(albedo_labels.astype(np.int16), np.ones_like(depth)) & on_plane
        edges_alb &= ~edges_occ
    right_range = np.where(depth_r > 0, depth_r, np.nan) * cam.ray_norm()
    arrays = {
        "left": _noisy(_grey(left_rgb), range_m, spec, "noise-left"),
        "right": _noisy(_grey(right_rgb), right_range, spec, "noise-right"),
        "left_rgb": left_rgb, "right_rgb": right_rgb, "depth": depth, "range": range_m,
        "disparity": disparity, "valid": valid, "instance": instance,
        "edges_occluding": edges_occ, "edges_albedo": edges_alb,
    }
    records = [p.record(rig, instance) for p in placed]
    if clutter:
        records.append({"id": CLUTTER_ID, "kind": "clutter", "count": len(clutter),
                         "ranges_m": [round(c.spec.range_m, 3) for c in clutter],
                         "pixels": int(np.count_nonzero(instance == CLUTTER_ID))})
    return Frame(arrays, spec.to_dict(), rig_dict, records)


def _visible_in_right(depth: NDArray, disparity: NDArray, depth_r: NDArray) -> NDArray:
    """Left pixels whose scene point the right camera sees (not occluded, in its image)."""
    h, w = depth.shape
    hit = np.isfinite(depth)
    u_r = np.arange(w)[None, :] - np.where(hit, disparity, 0)
    inside = hit & (u_r >= 0) & (u_r <= w - 1)
    col = np.clip(np.rint(u_r), 0, w - 1).astype(np.intp)
    z_r = depth_r[np.arange(h)[:, None], col]
    return inside & (z_r > 0) & (np.abs(z_r - depth) <= 0.01 * depth + 0.02)
