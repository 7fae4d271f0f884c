"""Rendering a SceneSpec into a Frame: pyrender on OSMesa, one renderer per process.

:func:`render` runs five named steps:

1. :func:`_place_objects`: world poses of the spec's objects and of the scattered rocks.
2. :func:`_build_stage`: the pyrender scene: terrain, objects, merged clutter, the sun and
   the sky light, the camera.
3. :func:`_render_views`: the GL passes: left colour and depth, right colour and depth.
   The left pass's alpha channel carries the instance ids (each node's material alpha
   is its index), or on dot planes the dot labels (the texture's alpha); a segmentation
   pass is drawn only for a dot plane with objects on it.
4. :func:`_ground_truth`: depth, range, disparity, instance ids, visibility in the right
   view, occluding and albedo edges, and the noisy grey images.
5. :func:`_records`: one record per object, and one for the clutter.
"""

from __future__ import annotations

import atexit
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import trimesh
from numpy.typing import NDArray

from rangescale.camera import PinholeCamera
from scenes.frame import Frame, with_derived
from scenes.gl import load_pyrender, open_renderer, split_alpha
from scenes.meshes import (
    ORDNANCE_PRESETS,
    Heightfield,
    ordnance_mesh,
    rock_mesh,
    stick_mesh,
    terrain_mesh,
    vertex_normals,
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
#: Instance id of the terrain (0 is "nothing hit"; objects count from 2).
TERRAIN_ID = 1
#: World size of one dot-texture tile, metres (the 5 mm texel of the gravel, 400 texels).
DOT_TILE_M = 2.0

#: How far ahead the terrain reaches, metres. The top row of the default rig looks 0.35
#: degrees below the horizon and meets flat ground 245 m ahead; 400 m leaves room for
#: relief and for rigs tilted a little less, so the view never shows the terrain's edge.
TERRAIN_REACH_M = 400.0
#: Near clip plane, metres: as far as the scene allows, since depth resolution is
#: ``Z**2 / (ZNEAR_M * 2**24)`` (1e-4 m at 30 m). The nearest visible ground of the
#: default rig is about 2 m away (1.6 m on a warped dot plane).
ZNEAR_M = 0.5
#: Far clip plane, metres: past the terrain's far corners (TERRAIN_REACH_M ahead and 264 m
#: to the side, 479 m away), so no rendered surface is clipped.
ZFAR_M = 500.0

#: Background where no surface is hit (linear RGBA, a pale sky); the default view is all
#: ground, so it shows only for rigs that see past TERRAIN_REACH_M.
BACKGROUND_RGBA = (0.75, 0.78, 0.82, 1.0)
#: Uniform ambient light (linear RGB): lifts shadowed sides off black.
AMBIENT_RGB = (0.2, 0.2, 0.2)
#: Sun intensity (pyrender units). With the sky and ambient light, sunlit gravel renders
#: at 100-190 of 255 on average and under 0.2% of the pixels saturate.
SUN_INTENSITY = 3.0
#: Sky light from straight above, 40% of the sun: sides turned from the sun still shade
#: with their normal, as under a real sky, instead of going flat under ambient light.
SKY_INTENSITY = 1.2
#: Range of the sun's elevation, degrees: high enough that objects cast no long shadows
#: (there are no shadow passes), low enough to model their sides.
SUN_ELEVATION_DEG = (35.0, 65.0)

#: Visibility in the right view: the depth there, at the left pixel's reprojection rounded
#: to the nearest column, may differ from the left depth by this fraction of Z (a surface
#: slanted sideways changes depth across the up-to-half-pixel rounding) ...
VISIBLE_REL_TOL = 0.01
#: ... plus this many metres (the depth buffer's resolution at 40 m, with margin).
VISIBLE_ABS_TOL_M = 0.02

#: Display gamma of the renderer's 8-bit output, undone to get linear intensities.
DISPLAY_GAMMA = 2.2
#: Rec. 709 luminance weights of linear RGB.
LUMA_WEIGHTS = np.array([0.2126, 0.7152, 0.0722], np.float32)
#: 8-bit value to linear intensity, the same numbers as computing the power per pixel.
_LINEAR_LUT = (np.arange(256, dtype=np.float32) / 255.0) ** DISPLAY_GAMMA

#: Clutter rocks: size (longest axis) range in metres, drawn log-uniformly ...
ROCK_SIZE_M = (0.05, 0.4)
#: ... range from the camera, metres, uniform ...
ROCK_RANGE_M = (3.0, 30.0)
#: ... and bearing as a fraction of the half field of view, keeping them off the border.
ROCK_BEARING_FRACTION = 0.9
#: Pixels a rock's ground point must keep from the image border.
ROCK_BORDER_PX = 2.0
#: Draws of range and bearing per rock before it is left out (only a very narrow rig
#: needs more than a few).
ROCK_PLACEMENT_TRIES = 20
#: Share of the clutter that is elongated (length over width 3, against 1.3).
ELONGATED_ROCK_FRACTION = 0.25
ROCK_ELONGATION = {"rock": 1.3, "elongated_rock": 3.0}
#: Rock height as a fraction of its length: flat-lying stones, none taller than long.
ROCK_HEIGHT_RATIO = (0.4, 0.8)
#: Roughness of rock (dull: no highlight, unlike the painted ordnance at 0.75).
ROCK_ROUGHNESS = 0.95
#: Depth of the clutter node below the terrain's (the world origin), metres. pyrender
#: draws nodes far to near, sorted by their pose's distance from the camera; at the same
#: distance their order came from a set and varied between processes, and so did the
#: few pixels where rock and ground tie in the 24-bit depth buffer. This offset makes the
#: clutter the farther node, drawn first and winning those ties, in every process; it is
#: far below float32 resolution, so it moves no vertex.
CLUTTER_SORT_OFFSET_M = 2.0**-40
#: Wavelengths of the gravel's albedo variation, metres: longer than the 8 m texture tile,
#: so the tile's period does not show as a pattern over the field.
ALBEDO_WAVELENGTHS_M = (15.0, 60.0)
#: The dot labels are an alpha of 0 or 255; the filtered value is split in half at dot
#: edges.
LABEL_THRESHOLD = 127
#: Alpha of the clear colour (BACKGROUND_RGBA's 1.0): "nothing hit" in the id channel, so
#: up to 254 nodes (terrain, objects, clutter) get their own alpha.
ALPHA_NOTHING = 255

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
def _texture(kind: str, variant: int, dot_radius: float = 0.0):
    """pyrender Texture objects, cached so that the GL upload happens once per process.
    The dot texture carries the dot labels in its alpha (the shader passes the texture's
    alpha to the output untouched, and colour does not depend on it)."""
    pyrender = load_pyrender()
    if kind == "gravel":
        return pyrender.Texture(source=gravel_texture(variant), source_channels="RGB")
    albedo, label = dot_texture(dot_radius, DOT_TILE_M, variant=variant)
    return pyrender.Texture(source=np.dstack([albedo, label]), source_channels="RGBA")


def _material(pyrender, colour=(1.0, 1.0, 1.0), texture=None, roughness=1.0, alpha=1.0):
    # alphaMode stays OPAQUE: pyrender then neither blends nor reorders by transparency,
    # and the alpha reaches the framebuffer as it is.
    return pyrender.MetallicRoughnessMaterial(
        baseColorFactor=(*colour, alpha), baseColorTexture=texture, metallicFactor=0.0,
        roughnessFactor=roughness, doubleSided=True)


def _primitive(pyrender, vertices: NDArray, faces: NDArray, material, *,
               normals: NDArray | None = None, uv: NDArray | None = None,
               gain: NDArray | None = None):
    """A pyrender primitive; ``gain`` is (N,) grey or (N, 4) RGBA vertex multipliers."""
    colours = None
    if gain is not None:
        gain = np.asarray(gain, np.float32)
        colours = gain if gain.ndim == 2 else np.concatenate(
            [np.repeat(gain[:, None], 3, 1), np.ones((len(gain), 1))], 1)
    if normals is None:
        normals = vertex_normals(vertices, faces)
    return pyrender.Primitive(
        positions=np.asarray(vertices, np.float32), normals=normals.astype(np.float32),
        texcoord_0=uv, color_0=None if colours is None else colours.astype(np.float32),
        indices=np.asarray(faces, np.uint32), material=material)


@lru_cache(maxsize=16)
def _ordnance_geometry(preset: str, length: float, diameter: float):
    """Vertices, faces and normals of an ordnance body (read-only): every frame of a
    family uses the same few, and building and shading the mesh is the cost."""
    mesh = ordnance_mesh(ORDNANCE_PRESETS[preset], length, diameter)
    arrays = (np.array(mesh.vertices), np.array(mesh.faces))
    out = (*arrays, vertex_normals(*arrays))
    for a in out:
        a.flags.writeable = False
    return out


class _Placed:
    """An object's world pose and geometry, computed once from its spec."""

    def __init__(self, obj: ObjectSpec, index: int, height: Heightfield, rig: VehicleRig,
                 rng: np.random.Generator):
        self.spec, self.id = obj, index
        axis_height = (0.5 - obj.buried) * obj.diameter
        centre = rig.ground_point(obj.range_m, obj.bearing_deg, height=axis_height,
                                  relief=height)
        if centre is None:  # the range is to the centre, which rests on the relief
            raise ValueError(f"object {index} ({obj.kind}): range_m={obj.range_m} is "
                             "closer than the ground below the camera")
        az = math.radians(obj.bearing_deg + obj.yaw_deg)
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
        self.vertices, self.faces, self.normals = self._geometry(rng)
        self.colour, self.roughness = self._look(rng)
        if not rig.in_view(centre[None])[0]:
            uv = rig.project(centre[None])[0]
            raise ValueError(f"object {index} ({obj.kind}) at range_m={obj.range_m}, "
                             f"bearing_deg={obj.bearing_deg} is outside the view "
                             f"(centre projects to u={uv[0]:.0f}, v={uv[1]:.0f})")

    def _geometry(self, rng):
        """Object-frame vertices, faces and (for the shared ordnance bodies) normals."""
        o = self.spec
        if o.kind == "ordnance":
            if o.preset not in ORDNANCE_PRESETS:
                raise ValueError(f"Unknown ordnance `preset` {o.preset!r}; choose one of "
                                 f"{sorted(ORDNANCE_PRESETS)}")
            return _ordnance_geometry(o.preset, o.length, o.diameter)
        if o.kind == "stick":
            mesh = stick_mesh(o.length, o.diameter)
        else:
            mesh = rock_mesh(rng, o.length, o.diameter, elongation=ROCK_ELONGATION[o.kind])
            mesh.apply_translation((0, 0, -0.5 * o.diameter))  # centre, like the others
        return np.asarray(mesh.vertices), np.asarray(mesh.faces), None

    def _look(self, rng):
        # Colours as one would pick them (sRGB), converted to the linear albedo the
        # shader expects.
        kind = self.spec.kind
        if kind == "ordnance":  # olive drab paint, a little sheen
            srgb, rough = np.array([0.27, 0.29, 0.20]) * rng.uniform(0.85, 1.15), 0.75
        elif kind == "stick":
            srgb, rough = np.array([0.45, 0.34, 0.22]) * rng.uniform(0.8, 1.2), 0.9
        else:
            srgb = rng.normal(0.5, 0.08) * np.array([1.0, 0.95, 0.86])
            rough = ROCK_ROUGHNESS
        return tuple(np.clip(srgb, 0, 1) ** DISPLAY_GAMMA), rough

    def world_vertices(self) -> NDArray[np.float64]:
        """The vertices moved to the object's pose, as trimesh moves them."""
        return trimesh.transformations.transform_points(self.vertices, self.pose)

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


def _relief(spec: SceneSpec) -> Heightfield:
    """The ground's height field: the warp of a dot plane, else the terrain relief."""
    return Heightfield(substream(spec.seed, "relief"),
                       spec.warp if spec.texture == "dots" else spec.relief)


def _place_objects(spec: SceneSpec, rig: VehicleRig,
                   relief: Heightfield) -> tuple[list[_Placed], list[_Placed]]:
    """The spec's objects (ids 2, 3, ...) and the scattered clutter rocks, placed."""
    look_rng = substream(spec.seed, "looks")
    placed = [_Placed(o, i + 2, relief, rig, look_rng) for i, o in enumerate(spec.objects)]
    clutter = [_Placed(o, CLUTTER_ID, relief, rig, look_rng)
               for o in _scatter_rocks(spec, rig)]
    return placed, clutter


def _scatter_rocks(spec: SceneSpec, rig: VehicleRig) -> list[ObjectSpec]:
    """Clutter: rocks of ROCK_SIZE_M placed uniformly over the view, from the seed."""
    rng = substream(spec.seed, "rocks")
    rocks = []
    cam = rig.camera
    half_fov = math.degrees(math.atan(cam.width / 2 / cam.fx))
    log_size = (np.log(ROCK_SIZE_M[0]), np.log(ROCK_SIZE_M[1]))
    for _ in range(spec.rocks):
        size = float(np.exp(rng.uniform(*log_size)))
        kind = "elongated_rock" if rng.random() < ELONGATED_ROCK_FRACTION else "rock"
        for _attempt in range(ROCK_PLACEMENT_TRIES):
            r = float(rng.uniform(*ROCK_RANGE_M))
            b = float(rng.uniform(-ROCK_BEARING_FRACTION, ROCK_BEARING_FRACTION) * half_fov)
            ground = rig.ground_point(r, b)
            if ground is not None and rig.in_view(ground[None], margin=ROCK_BORDER_PX)[0]:
                break
        else:
            continue  # no place in view for this rock (a very narrow rig): leave it out
        rocks.append(ObjectSpec(kind, size, size * float(rng.uniform(*ROCK_HEIGHT_RATIO)), r, b,
                                float(rng.uniform(0, 180))))
    return rocks


@dataclass
class _Stage:
    """A pyrender scene ready to draw, with what the passes need."""

    scene: object  # pyrender.Scene
    camera: object  # its camera node
    seg_map: dict  # mesh node -> segmentation colour (instance id in red + 256 green)
    #: alpha -> instance id; None when the alpha holds dot labels (or there are more
    #: nodes than alpha values)
    alpha_ids: NDArray[np.int16] | None

    @property
    def needs_segmentation(self) -> bool:
        """Whether ids need a SEG pass: the alpha holds no ids and there is more than the
        terrain to tell apart."""
        return self.alpha_ids is None and len(self.seg_map) > 1


def _id_colour(index: int) -> tuple[int, int, int]:
    return (index % 256, index // 256, 0)


def _build_stage(spec: SceneSpec, rig: VehicleRig, relief: Heightfield,
                 placed: list[_Placed], clutter: list[_Placed]) -> _Stage:
    """The scene: terrain, objects, merged clutter, lights, and the left camera.

    Node k (terrain 1, objects 2, 3, ..., clutter last) gets the material alpha k / 255,
    so the left colour pass writes its instance in the alpha channel; dot planes use the
    alpha for their labels instead.
    """
    pyrender = load_pyrender()
    scene = pyrender.Scene(bg_color=BACKGROUND_RGBA, ambient_light=AMBIENT_RGB)
    ids = [TERRAIN_ID] + [p.id for p in placed] + ([CLUTTER_ID] if clutter else [])
    alpha_ids = None
    if spec.texture != "dots" and len(ids) < ALPHA_NOTHING:
        alpha_ids = np.zeros(256, np.int16)
        alpha_ids[1:len(ids) + 1] = ids

    def alpha(k: int) -> float:
        return 1.0 if alpha_ids is None else k / 255.0

    terrain = _add_terrain(pyrender, scene, spec, relief, alpha(1))
    seg_map = {terrain: _id_colour(TERRAIN_ID)}
    for k, p in enumerate(placed, start=2):
        primitive = _primitive(pyrender, p.vertices, p.faces,
                               _material(pyrender, p.colour, roughness=p.roughness,
                                         alpha=alpha(k)),
                               normals=p.normals)
        seg_map[scene.add(pyrender.Mesh([primitive]), pose=p.pose)] = _id_colour(p.id)
    if clutter:
        node = _add_clutter(pyrender, scene, clutter, alpha(len(placed) + 2))
        seg_map[node] = _id_colour(CLUTTER_ID)
    _add_lights(pyrender, scene, spec)
    cam = rig.camera
    # pyrender's pixel centres sit at i + 0.5, OpenCV's (ours) at i.
    camera = pyrender.IntrinsicsCamera(cam.fx, cam.fy, cam.cx + 0.5, cam.cy + 0.5,
                                       znear=ZNEAR_M, zfar=ZFAR_M)
    return _Stage(scene, scene.add(camera, pose=rig.gl_pose()), seg_map, alpha_ids)


def _add_terrain(pyrender, scene, spec: SceneSpec, relief: Heightfield, alpha: float):
    """Add the textured ground (gravel, or dots with their labels in the alpha)."""
    uv_rng = substream(spec.seed, "uv")
    variant = int(uv_rng.integers(GRAVEL_VARIANTS))
    gravel = spec.texture == "gravel"
    mesh = terrain_mesh(relief, y_max=TERRAIN_REACH_M,
                        uv_scale=GRAVEL_TILE_M if gravel else DOT_TILE_M,
                        uv_angle=float(uv_rng.uniform(0, 2 * np.pi)),
                        uv_offset=uv_rng.uniform(0, 1, 2),
                        albedo_field=Heightfield(substream(spec.seed, "albedo"), 1.0,
                                                 wavelengths=ALBEDO_WAVELENGTHS_M)
                        if gravel else None)
    texture = _texture("gravel", variant) if gravel else _texture("dots", 0, spec.dot_radius)
    return scene.add(pyrender.Mesh([_primitive(
        pyrender, mesh.vertices, mesh.faces, _material(pyrender, texture=texture, alpha=alpha),
        uv=mesh.visual.uv, gain=mesh.metadata.get("vertex_gain"))]))


def _add_clutter(pyrender, scene, clutter: list[_Placed], alpha: float):
    """All clutter rocks as one mesh with per-vertex colours (one draw instead of many)."""
    vertices = [p.world_vertices() for p in clutter]
    offsets = np.cumsum([0] + [len(v) for v in vertices[:-1]])
    faces = np.concatenate([p.faces + o for p, o in zip(clutter, offsets, strict=True)])
    # The colour as an 8-bit sRGB vertex colour and back to linear, as a textured
    # trimesh would store it.
    rgba8 = [np.array([*(np.array(p.colour) ** (1 / DISPLAY_GAMMA) * 255), 255]).astype(np.uint8)
             for p in clutter]
    colours = np.concatenate([np.repeat(c[None], len(v), 0)
                              for c, v in zip(rgba8, vertices, strict=True)])
    vertices = np.concatenate(vertices)
    pose = np.eye(4)
    pose[2, 3] = -CLUTTER_SORT_OFFSET_M
    return scene.add(pyrender.Mesh([_primitive(
        pyrender, vertices, faces, _material(pyrender, roughness=ROCK_ROUGHNESS, alpha=alpha),
        gain=_linear_colours(colours))]), pose=pose)


def _linear_colours(rgba8: NDArray[np.uint8]) -> NDArray[np.float32]:
    """sRGB 8-bit vertex colours ``(N, 4)`` as linear RGBA multipliers."""
    rgba = rgba8.astype(np.float32) / 255.0
    rgba[:, :3] **= DISPLAY_GAMMA
    return rgba


def _add_lights(pyrender, scene, spec: SceneSpec) -> None:
    """The sun, from a seeded direction, and the sky light from straight above."""
    sun_rng = substream(spec.seed, "sun")
    elev = math.radians(sun_rng.uniform(*SUN_ELEVATION_DEG))
    azim = sun_rng.uniform(0, 2 * np.pi)
    travel = -np.array([math.cos(elev) * math.sin(azim), math.cos(elev) * math.cos(azim),
                        math.sin(elev)])  # the direction the light travels
    x = np.cross([0.0, 0.0, 1.0], travel) if abs(travel[2]) < 0.999 else np.array([1.0, 0, 0])
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(travel, x), -travel], 1)  # lights look down -z
    scene.add(pyrender.DirectionalLight(intensity=SUN_INTENSITY), pose=pose)
    scene.add(pyrender.DirectionalLight(intensity=SKY_INTENSITY), pose=np.eye(4))


@dataclass
class _Views:
    """What the GL passes return (pyrender's arrays: depth is planar Z, 0 for no hit)."""

    left_rgb: NDArray[np.uint8]
    left_depth: NDArray[np.float32]
    left_alpha: NDArray[np.uint8]  # node index (see _build_stage) or dot label
    right_rgb: NDArray[np.uint8]
    right_depth: NDArray[np.float32]
    segmentation: NDArray[np.uint8] | None  # SEG pass colours, when one was drawn


def _render_views(stage: _Stage, rig: VehicleRig, timings: dict | None = None) -> _Views:
    """Draw the passes; ``timings`` (when given) receives each pass's seconds."""
    pyrender = load_pyrender()
    scene, cam = stage.scene, stage.camera
    r = _get_renderer(rig.camera.width, rig.camera.height)
    with _timed(timings, "pass: left colour+depth"):
        left_rgba, left_depth = r.render(scene, pyrender.RenderFlags.RGBA)
        left_rgb, left_alpha = split_alpha(r, left_rgba)
    segmentation = None
    if stage.needs_segmentation:
        with _timed(timings, "pass: left segmentation"):
            segmentation, _ = r.render(scene, pyrender.RenderFlags.SEG, stage.seg_map)
    scene.set_pose(cam, rig.gl_pose(right=True))
    with _timed(timings, "pass: right colour+depth"):
        right_rgb, right_depth = r.render(scene)
    return _Views(left_rgb, left_depth, left_alpha, right_rgb, right_depth, segmentation)


@contextmanager
def _timed(timings: dict | None, name: str) -> Iterator[None]:
    start = time.perf_counter()
    yield
    if timings is not None:
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - start


def _rig_record(rig: VehicleRig) -> dict:
    cam = rig.camera
    return {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy, "width": cam.width,
            "height": cam.height, "baseline": rig.stereo.baseline,
            "left_pose": rig.left_pose.tolist(), "right_pose": rig.right_pose.tolist()}


def _ground_truth(spec: SceneSpec, rig: VehicleRig, views: _Views,
                  stage_alpha_ids: NDArray[np.int16] | None) -> dict[str, NDArray]:
    """Every array of the frame (see :data:`scenes.frame.ARRAYS`) from the passes;
    ``stage_alpha_ids`` as in :class:`_Stage`."""
    depth = np.where(views.left_depth > 0, views.left_depth, np.nan).astype(np.float32)
    derived = with_derived({"depth": depth}, _rig_record(rig))
    range_m, disparity = derived["range"], derived["disparity"]
    hit = np.isfinite(depth)
    if stage_alpha_ids is not None:
        instance = np.where(hit, stage_alpha_ids[views.left_alpha], 0).astype(np.int16)
    else:
        instance = _instance(views.segmentation, depth)
    edges_occ = _boundaries(instance, depth)
    edges_alb = np.zeros(depth.shape, bool)
    if spec.texture == "dots":  # the alpha holds the dot labels
        edges_alb = _label_boundaries(views.left_alpha > LABEL_THRESHOLD,
                                      within=instance == TERRAIN_ID) & ~edges_occ
    right_range = (np.where(views.right_depth > 0, views.right_depth, np.nan)
                   * _ray_norm(rig.camera))
    return {
        "left": _noisy(_grey(views.left_rgb), range_m, spec, "noise-left"),
        "right": _noisy(_grey(views.right_rgb), right_range, spec, "noise-right"),
        "left_rgb": views.left_rgb, "right_rgb": views.right_rgb, "depth": depth,
        "range": range_m, "disparity": disparity,
        "valid": _visible_in_right(depth, disparity, views.right_depth),
        "instance": instance, "edges_occluding": edges_occ, "edges_albedo": edges_alb,
    }


@lru_cache(maxsize=4)
def _ray_norm(camera: PinholeCamera) -> NDArray[np.float64]:
    out = camera.ray_norm()
    out.flags.writeable = False
    return out


def _instance(segmentation: NDArray[np.uint8] | None, depth: NDArray) -> NDArray[np.int16]:
    """Instance ids from the segmentation colours (red + 256 green); 0 where nothing was
    hit. Without a segmentation the terrain is the only surface."""
    hit = np.isfinite(depth)
    if segmentation is None:
        return np.where(hit, TERRAIN_ID, 0).astype(np.int16)
    instance = segmentation[..., 0].astype(np.int16) + 256 * segmentation[..., 1].astype(np.int16)
    instance[~hit] = 0
    return instance


def _grey(rgb: NDArray[np.uint8]) -> NDArray[np.float32]:
    """Linear luminance in [0, 1] of the renderer's gamma-encoded output."""
    return (np.take(_LINEAR_LUT, rgb) @ LUMA_WEIGHTS).astype(np.float32)


def _noisy(image: NDArray[np.float32], range_m: NDArray, spec: SceneSpec,
           stream: str) -> NDArray[np.float32]:
    """``image`` blurred, plus Gaussian noise of sd ``sqrt(sensor_sd**2 + (range_sd /
    R)**2)`` from the seeded ``stream``, clipped to [0, 1]."""
    n = spec.noise
    out = image
    if n.blur_sigma > 0:
        out = cv2.GaussianBlur(out, (0, 0), n.blur_sigma, borderType=cv2.BORDER_REPLICATE)
    sd = n.sensor_sd
    if n.range_sd > 0:
        with np.errstate(divide="ignore", invalid="ignore"):
            extra = np.where(np.isfinite(range_m) & (range_m > 0), n.range_sd / range_m, 0.0)
        sd = np.sqrt(np.float64(sd) ** 2 + extra**2)  # float64, as extra is float32
    noise = substream(spec.seed, stream).standard_normal(out.shape)
    noise *= sd
    out = out + noise.astype(np.float32)
    return np.clip(out, 0.0, 1.0, out=out)


def _label_boundaries(labels: NDArray, *, within: NDArray | None = None) -> NDArray[np.bool_]:
    """Pixels whose right or lower 4-neighbour has another label (the upper or left pixel
    of each changing pair); with ``within``, only pairs of which both pixels are in it."""
    change_v = labels[:-1] != labels[1:]
    change_h = labels[:, :-1] != labels[:, 1:]
    if within is not None:
        change_v &= within[:-1] & within[1:]
        change_h &= within[:, :-1] & within[:, 1:]
    out = np.zeros(labels.shape, bool)
    out[:-1] |= change_v
    out[:, :-1] |= change_h
    return out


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


def _visible_in_right(depth: NDArray, disparity: NDArray, depth_r: NDArray) -> NDArray:
    """Left pixels whose scene point the right camera sees (not occluded, in its image).

    The point of left pixel (v, u) lands at u - d in the right image (rectified rig); it
    is visible when the right depth at the nearest pixel there matches its own depth
    (both cameras look the same way, so a point has the same Z in both) within
    ``VISIBLE_REL_TOL * Z + VISIBLE_ABS_TOL_M``.
    """
    w = depth.shape[1]
    hit = np.isfinite(depth)
    u_r = np.arange(w)[None, :] - np.where(hit, disparity, 0)
    inside = hit & (u_r >= 0) & (u_r <= w - 1)
    col = np.clip(np.rint(u_r), 0, w - 1).astype(np.intp)
    z_r = np.take_along_axis(depth_r, col, axis=1)
    return inside & (z_r > 0) & (np.abs(z_r - depth) <= VISIBLE_REL_TOL * depth
                                 + VISIBLE_ABS_TOL_M)


def _records(rig: VehicleRig, placed: list[_Placed], clutter: list[_Placed],
             instance: NDArray) -> list[dict]:
    """One record per object, then one for all the clutter (when there is any)."""
    records = [p.record(rig, instance) for p in placed]
    if clutter:
        records.append({"id": CLUTTER_ID, "kind": "clutter", "count": len(clutter),
                        "ranges_m": [round(c.spec.range_m, 3) for c in clutter],
                        "pixels": int(np.count_nonzero(instance == CLUTTER_ID))})
    return records


def render(spec: SceneSpec, *, timings: dict[str, float] | None = None) -> Frame:
    """Render ``spec``: left and right images, depth, range, disparity, masks, edges.

    Parameters
    ----------
    spec : SceneSpec
    timings : dict, optional
        When given, receives the seconds spent in each step and each GL pass (keys such
        as ``"place objects"``, ``"pass: left colour+depth"``), for benchmarks.

    Raises
    ------
    ValueError
        For an object that is outside the view or closer than the ground allows, or an
        unknown ordnance preset.
    scenes.gl.RenderUnavailable
        When no off-screen GL context can be opened.
    """
    global RENDER_COUNT
    rig = build_rig(spec.rig)
    with _timed(timings, "place objects"):
        relief = _relief(spec)
        placed, clutter = _place_objects(spec, rig, relief)
    with _timed(timings, "build scene"):
        stage = _build_stage(spec, rig, relief, placed, clutter)
    views = _render_views(stage, rig, timings)
    RENDER_COUNT += 1
    with _timed(timings, "ground truth"):
        arrays = _ground_truth(spec, rig, views, stage.alpha_ids)
        records = _records(rig, placed, clutter, arrays["instance"])
    return Frame(arrays, spec.to_dict(), _rig_record(rig), records)
