"""Rendering a SceneSpec into a Frame: pyrender on OSMesa, one renderer per process.

:func:`render` runs five named steps:

1. :func:`_place_objects`: world poses of the spec's objects, and the clutter: the
   Golombek-Rapp rock population and the distractors (:func:`_scatter_clutter`).
2. :func:`_build_stage`: the pyrender scene: terrain, objects, merged clutter, the sun and
   the sky light, the camera.
3. :func:`_render_views`: the GL passes: left colour and depth, right colour and depth.
   The left pass's alpha channel carries the instance ids (each node's material alpha
   is its index), or on dot planes the dot labels (the texture's alpha); a segmentation
   pass is drawn only for a dot plane with objects on it.
4. :func:`_ground_truth`: depth, range, disparity, instance ids, visibility in the right
   view, occluding and albedo edges, and the noisy grey images.
5. :func:`_records`: one record per object, one for the rocks, one for the distractors.
"""

from __future__ import annotations

import atexit
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy import ndimage as ndi

from rangescale.camera import PinholeCamera
from scenes.frame import Frame, with_derived
from scenes.gl import (
    add_node,
    check_pose,
    load_pyrender,
    open_renderer,
    render_multisampled,
    split_alpha,
    texture,
)
from scenes.meshes import (
    ORDNANCE_PRESETS,
    Heightfield,
    furrow_mesh,
    ordnance_mesh,
    rock_mesh,
    stick_mesh,
    terrain_mesh,
    vertex_normals,
)
from scenes.rig import VehicleRig, build_rig
from scenes.spec import ObjectSpec, SceneSpec, substream
from scenes.terrain import (
    MeshBatch,
    rock_axes,
    rock_batch,
    sample_ground_points,
    sample_rock_diameters,
    trapezoid_area,
)
from scenes.textures import (
    ALBEDO_BETA,
    ALBEDO_MIN_WAVELENGTH_TEXELS,
    ALBEDO_TILE_SD,
    GRAVEL_TEXEL_M,
    GRAVEL_TILE_M,
    dot_texture,
    gravel_texture,
)

#: Relative depth jump between 4-neighbours that counts as an occluding contour. The
#: flat ground at the top of the default view changes by about 3.5% per row.
DEPTH_JUMP = 0.10
#: Number of gravel tile variants; each scene draws one, rotated and offset. One: a
#: second would be re-uploaded to the GL context whenever consecutive frames differ.
GRAVEL_VARIANTS = 1
#: Instance id shared by all scattered clutter rocks (merged into one mesh: drawing
#: hundreds of nodes is what makes pyrender slow) ...
CLUTTER_ID = 1000
#: ... and by all the distractors (sticks, elongated rocks, furrows), another mesh.
DISTRACTOR_ID = 1001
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

#: The clutter population (``spec.clutter``, scenes.terrain) is drawn over the ground
#: from ``CLUTTER_NEAR_M`` to ``CLUTTER_REACH_M`` ahead (past the study's 30 m) ...
CLUTTER_NEAR_M = 1.0
CLUTTER_REACH_M = 50.0
#: ... within ``|x| <= w0 + w1 y`` (the default view's half width is 0.54 y; the margin
#: covers the right camera and wider rigs, and rocks outside both views are dropped).
CLUTTER_HALF_WIDTH = (1.5, 0.75)
#: A rock is meshed only where it spans this many pixels (its long axis at its range);
#: smaller ones would be sub-pixel specks the gravel albedo already stands for.
ROCK_MIN_PX = 2.0
#: Level of detail: an octahedron (8 faces) for rocks under 8 pixels across, icospheres
#: of 20, 80 and 320 faces under 24, under 60 and from 60: a 5-pixel rock needs no 320
#: faces, and at the default clutter 70 % of the meshed rocks are under 8 pixels. The
#: GL passes cost about in proportion to the faces drawn.
ROCK_LOD_PX = (8.0, 24.0, 60.0)
#: Rocks are sunk by this fraction of their height below the lowest ground under them.
ROCK_SINK = 0.05
#: Distractors per square metre per unit of ``clutter``: 0.005 per m^2 at the default
#: k = 0.05, about 10 on the 2,020 m^2 trapezoid they are scattered over (1-50 m, before
#: view culling), 38 at Pathfinder's 0.19. Not a published statistic: chosen so that
#: distractors grow in proportion to the rocks.
DISTRACTORS_PER_M2_PER_K = 0.1
#: Distractor kinds and their width ranges, metres (log-uniform): object-like widths at
#: several world sizes, spanning the 7 cm rocket to the 36 cm large bomb.
DISTRACTOR_WIDTH_M = {"stick": (0.03, 0.12), "elongated_rock": (0.07, 0.4),
                      "furrow": (0.07, 0.4)}
#: Their lengths, metres (uniform); an elongated rock is three times as long as wide.
DISTRACTOR_LENGTH_M = {"stick": (0.6, 2.5), "furrow": (1.0, 3.0)}
#: Legacy scattered rocks (``spec.rocks``): size (longest axis) range in metres, drawn
#: log-uniformly ...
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
#: The same for the distractors' node: another distance, so the order is fixed too.
DISTRACTOR_SORT_OFFSET_M = 2.0**-39
#: Wavelengths of the terrain's albedo gain, metres: from the 8 m texture tile (which
#: holds the 1/f field below it) to 128 m, with the tile's spectrum (ALBEDO_BETA) ...
ALBEDO_WAVELENGTHS_M = (GRAVEL_TILE_M, 128.0)
#: ... in this many waves (six per octave), and with the sd that gives each octave the
#: variance it has in the tile (beta = 2: equal variance per octave).
ALBEDO_WAVES = 24
ALBEDO_FIELD_SD = ALBEDO_TILE_SD * math.sqrt(
    math.log2(ALBEDO_WAVELENGTHS_M[1] / ALBEDO_WAVELENGTHS_M[0])
    / math.log2(GRAVEL_TILE_M / (ALBEDO_MIN_WAVELENGTH_TEXELS * GRAVEL_TEXEL_M)))
#: Relief spectrum: ``P(f) ~ f**-RELIEF_BETA`` in 2-D, a profile spectrum ``~ f**-2``
#: (Brownian), as measured on natural and man-made ground from centimetres to kilometres
#: (Sayles & Thomas 1978, Nature 271, 431-434, doi:10.1038/271431a0; Turcotte 1997,
#: Fractals and Chaos in Geology and Geophysics, 2nd ed., ch. 7) ...
RELIEF_BETA = 3.0
#: ... over 8-128 m: the lower end twice the 4 m wavelength that makes object-wide
#: stripes at 30 m (scenes.meshes.Heightfield); smaller relief comes from the rocks.
RELIEF_WAVELENGTHS_M = (8.0, 128.0)
#: Waves of the relief (six per octave, random directions: no single stripe pattern).
RELIEF_WAVES = 24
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
def _texture(kind: str, variant: int, dot_radius: float = 0.0, anisotropy: int = 1):
    """pyrender Texture objects, cached so that the GL upload happens once per process.
    The dot texture carries the dot labels in its alpha (the shader passes the texture's
    alpha to the output untouched, and colour does not depend on it)."""
    pyrender = load_pyrender()
    if kind == "gravel":
        return texture(pyrender, anisotropy=anisotropy, source=gravel_texture(variant),
                       source_channels="RGB")
    albedo, label = dot_texture(dot_radius, DOT_TILE_M, variant=variant)
    return texture(pyrender, anisotropy=anisotropy, source=np.dstack([albedo, label]),
                   source_channels="RGBA")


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
        elif o.kind == "furrow":
            mesh = furrow_mesh(o.length, o.diameter)
            mesh.apply_translation((0, 0, -0.5 * o.diameter))  # ground level at the axis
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
        elif kind == "furrow":  # turned, darker soil
            srgb, rough = np.array([0.34, 0.31, 0.26]) * rng.uniform(0.85, 1.15), 1.0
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
    """The ground's height field: the warp of a dot plane (one band, as in the paper's
    Fig. 3), else the terrain relief with a power-law spectrum (RELIEF_BETA)."""
    if spec.texture == "dots":
        return Heightfield(substream(spec.seed, "relief"), spec.warp)
    return Heightfield(substream(spec.seed, "relief"), spec.relief, RELIEF_WAVES,
                       RELIEF_WAVELENGTHS_M, beta=RELIEF_BETA)


@dataclass
class _Clutter:
    """Everything scattered on the ground: the rocks (one mesh) and the distractors."""

    rocks: MeshBatch  # the Golombek-Rapp population and the legacy ``spec.rocks``
    rock_diameters: NDArray[np.float64]  # (n,) footprint diameters, metres
    rock_ranges: NDArray[np.float64]  # (n,) range to each rock's centre, metres
    distractors: list[_Placed]

    @property
    def has_rocks(self) -> bool:
        return len(self.rock_diameters) > 0


def _place_objects(spec: SceneSpec, rig: VehicleRig,
                   relief: Heightfield) -> tuple[list[_Placed], _Clutter]:
    """The spec's objects (ids 2, 3, ...) and the clutter, placed."""
    look_rng = substream(spec.seed, "looks")
    placed = [_Placed(o, i + 2, relief, rig, look_rng) for i, o in enumerate(spec.objects)]
    legacy = [_Placed(o, CLUTTER_ID, relief, rig, look_rng)
              for o in _scatter_rocks(spec, rig)]
    return placed, _scatter_clutter(spec, rig, relief, placed, legacy)


def _clear_of(objects: list[_Placed], xy: NDArray, radius: NDArray) -> NDArray[np.bool_]:
    """Whether discs (centres ``(n, 2)``, radii ``(n,)``) miss every object's footprint
    (its rectangle, length by diameter, turned to its yaw): nothing is placed inside an
    object."""
    ok = np.ones(len(xy), bool)
    for p in objects:
        axis = p.pose[:2, 0] / max(np.linalg.norm(p.pose[:2, 0]), 1e-12)
        rel = xy - p.pose[:2, 3]
        along = np.abs(rel @ axis)
        across = np.abs(rel @ np.array([-axis[1], axis[0]]))
        ok &= ~((along <= p.spec.length / 2 + radius) & (across <= p.spec.diameter / 2 + radius))
    return ok


def _in_either_view(rig: VehicleRig, points: NDArray, pad: NDArray) -> NDArray[np.bool_]:
    """Whether points ``(n, 3)`` project within ``pad`` pixels outside the left or the
    right image (a rock partly in view is kept)."""
    cam = rig.camera
    out = np.zeros(len(points), bool)
    for right in (False, True):
        z = rig.world_to_camera(points, right)[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = rig.project(points, right)
        out |= ((z > 0) & (uv[:, 0] >= -pad) & (uv[:, 0] <= cam.width - 1 + pad)
                & (uv[:, 1] >= -pad) & (uv[:, 1] <= cam.height - 1 + pad))
    return out


def _scatter_clutter(spec: SceneSpec, rig: VehicleRig, relief: Heightfield,
                     placed: list[_Placed], legacy: list[_Placed]) -> _Clutter:
    """The ``spec.clutter`` population: Golombek-Rapp rocks as one vectorised mesh, and
    distractors, none inside an object; plus the legacy ``spec.rocks``.

    Rocks are drawn over the trapezoid CLUTTER_NEAR_M-CLUTTER_REACH_M ahead at the
    model's density (ROCK_MIN_DIAMETER_M-ROCK_MAX_DIAMETER_M, 4 cm-1 m), then kept where
    either camera sees them and they span ROCK_MIN_PX pixels or more.
    """
    box = {"y_near": CLUTTER_NEAR_M, "y_far": CLUTTER_REACH_M, "half_width": CLUTTER_HALF_WIDTH}
    area = trapezoid_area(**box)
    rng = substream(spec.seed, "clutter-rocks")
    diameter = sample_rock_diameters(rng, spec.clutter, area)
    n = len(diameter)
    xy = sample_ground_points(rng, n, **box) + rig.left_pose[:2, 3]
    axes = rock_axes(rng, diameter)
    yaw = rng.uniform(0, 2 * np.pi, n)
    tone = np.clip(rng.normal(0.5, 0.08, n), 0.2, 0.9)
    detail = substream(spec.seed, "clutter-rock-shapes")
    # Cull first on flat ground (cheap), then rest the kept rocks on the relief: the base
    # goes a little below the lowest ground under the rock (centre and four points half
    # its long axis away), so no gap shows on a slope.
    half = axes[:, 0] / 2
    flat = np.column_stack([xy, 0.375 * axes[:, 2]])
    px = rig.camera.fx * axes[:, 0] / np.maximum(
        np.linalg.norm(flat - rig.left_pose[:3, 3], axis=1), 1e-9)
    keep = np.nonzero((px >= ROCK_MIN_PX) & _clear_of(placed, xy, half)
                      & _in_either_view(rig, flat, px / 2 + 2))[0]
    diameter, xy, axes, yaw, tone, half = (a[keep] for a in (diameter, xy, axes, yaw, tone,
                                                               half))
    ground = np.min([relief(xy[:, 0] + dx * half, xy[:, 1] + dy * half)
                     for dx, dy in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))], axis=0)
    base = np.column_stack([xy, ground - ROCK_SINK * axes[:, 2]])
    centre = base + np.column_stack([np.zeros((len(base), 2)), 0.375 * axes[:, 2]])
    range_m = np.linalg.norm(centre - rig.left_pose[:3, 3], axis=1)
    px = rig.camera.fx * axes[:, 0] / np.maximum(range_m, 1e-9)
    lod = np.searchsorted(ROCK_LOD_PX, px, side="right")
    batches = [_placed_batch(legacy)] if legacy else []
    for level in range(len(ROCK_LOD_PX) + 1):
        m = lod == level
        batches.append(rock_batch(detail, axes[m], base[m], yaw[m], tone[m],
                                  level=level))
    legacy_d = np.array([p.spec.length for p in legacy])
    legacy_r = np.array([p.spec.range_m for p in legacy])
    # Rocks of the mesh in LOD order, the order of their vertices (legacy first).
    order = np.concatenate([np.nonzero(lod == level)[0]
                            for level in range(len(ROCK_LOD_PX) + 1)])
    return _Clutter(MeshBatch.concatenate(batches),
                    np.concatenate([legacy_d, diameter[order]]),
                    np.concatenate([legacy_r, range_m[order]]),
                    _scatter_distractors(spec, rig, relief, placed, area, box))


def _scatter_distractors(spec: SceneSpec, rig: VehicleRig, relief: Heightfield,
                         placed: list[_Placed], area: float, box: dict) -> list[_Placed]:
    """Sticks, elongated rocks and furrows, Poisson with mean ``DISTRACTORS_PER_M2_PER_K
    * clutter * area``, of DISTRACTOR_WIDTH_M widths, centres in view and clear of the
    objects."""
    rng = substream(spec.seed, "distractors")
    count = int(rng.poisson(DISTRACTORS_PER_M2_PER_K * spec.clutter * area))
    xy = sample_ground_points(rng, count, **box) + rig.left_pose[:2, 3]
    kinds = sorted(DISTRACTOR_WIDTH_M)
    kind = rng.integers(len(kinds), size=count)
    u = rng.random((count, 3))
    look_rng = substream(spec.seed, "distractor-looks")
    out = []
    for i in range(count):
        k = kinds[kind[i]]
        lo, hi = DISTRACTOR_WIDTH_M[k]
        width = float(np.exp(np.log(lo) + u[i, 0] * np.log(hi / lo)))
        if k == "elongated_rock":  # ObjectSpec: length, and height as the diameter
            length, diameter = 3.0 * width, 0.6 * width
        else:
            lo, hi = DISTRACTOR_LENGTH_M[k]
            length, diameter = float(lo + u[i, 1] * (hi - lo)), width
        x, y = xy[i]
        axis_height = 0.5 * diameter
        centre = np.array([x, y, float(relief(x, y)) + axis_height])
        if (not rig.in_view(centre[None], margin=ROCK_BORDER_PX)[0]
                or not _clear_of(placed, xy[i:i + 1], np.array([length / 2]))[0]):
            continue
        offset = centre - rig.left_pose[:3, 3]
        bearing = math.degrees(math.atan2(offset[0], offset[1]))
        obj = ObjectSpec(k, length, diameter, float(np.linalg.norm(offset)), bearing,
                         float(180.0 * u[i, 2]))
        out.append(_Placed(obj, DISTRACTOR_ID, relief, rig, look_rng))
    return out


def _placed_batch(parts: list[_Placed], relief: Heightfield | None = None) -> MeshBatch:
    """Placed meshes as one batch in world coordinates, with their colours (as 8-bit
    sRGB vertex colours, as a textured trimesh would store them). With ``relief``,
    furrows are draped over it: each vertex keeps its height above the ground level of
    the object's axis but follows the relief under it."""
    vertices, faces, colours, offset = [], [], [], 0
    for p in parts:
        v = p.world_vertices()
        if relief is not None and p.spec.kind == "furrow":
            local_z = p.vertices[:, 2] + 0.5 * p.spec.diameter  # height above ground level
            v[:, 2] = relief(v[:, 0], v[:, 1]) + local_z
        vertices.append(v)
        faces.append(p.faces + offset)
        offset += len(v)
        rgba8 = np.array([*(np.array(p.colour) ** (1 / DISPLAY_GAMMA) * 255), 255]).astype(
            np.uint8)
        colours.append(np.repeat(rgba8[None], len(v), 0))
    vertices = np.concatenate(vertices)
    faces = np.concatenate(faces)
    return MeshBatch(vertices, faces, vertex_normals(vertices, faces), np.concatenate(colours))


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
                 placed: list[_Placed], clutter: _Clutter) -> _Stage:
    """The scene: terrain, objects, merged rocks, merged distractors, lights, and the
    left camera.

    Node k (terrain 1, objects 2, 3, ..., then rocks, then distractors) gets the material
    alpha k / 255, so the left colour pass writes its instance in the alpha channel; dot
    planes use the alpha for their labels instead.
    """
    pyrender = load_pyrender()
    scene = pyrender.Scene(bg_color=BACKGROUND_RGBA, ambient_light=AMBIENT_RGB)
    ids = ([TERRAIN_ID] + [p.id for p in placed] + ([CLUTTER_ID] if clutter.has_rocks else [])
           + ([DISTRACTOR_ID] if clutter.distractors else []))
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
        seg_map[add_node(scene, pyrender.Mesh([primitive]), p.pose)] = _id_colour(p.id)
    k = len(placed) + 2
    if clutter.has_rocks:
        node = _add_batch(pyrender, scene, clutter.rocks, alpha(k), CLUTTER_SORT_OFFSET_M)
        seg_map[node] = _id_colour(CLUTTER_ID)
        k += 1
    if clutter.distractors:
        node = _add_batch(pyrender, scene, _placed_batch(clutter.distractors, relief),
                          alpha(k), DISTRACTOR_SORT_OFFSET_M)
        seg_map[node] = _id_colour(DISTRACTOR_ID)
    _add_lights(pyrender, scene, spec)
    cam = rig.camera
    # pyrender's pixel centres sit at i + 0.5, OpenCV's (ours) at i.
    camera = pyrender.IntrinsicsCamera(cam.fx, cam.fy, cam.cx + 0.5, cam.cy + 0.5,
                                       znear=ZNEAR_M, zfar=ZFAR_M)
    return _Stage(scene, add_node(scene, camera, rig.gl_pose()), seg_map, alpha_ids)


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
                                                 ALBEDO_WAVES, ALBEDO_WAVELENGTHS_M,
                                                 beta=ALBEDO_BETA)
                        if gravel else None, albedo_sd=ALBEDO_FIELD_SD)
    aniso = spec.render.anisotropy
    tex = (_texture("gravel", variant, anisotropy=aniso) if gravel
           else _texture("dots", 0, spec.dot_radius, anisotropy=aniso))
    return add_node(scene, pyrender.Mesh([_primitive(
        pyrender, mesh.vertices, mesh.faces, _material(pyrender, texture=tex, alpha=alpha),
        uv=mesh.visual.uv, gain=mesh.metadata.get("vertex_gain"))]))


def _add_batch(pyrender, scene, batch: MeshBatch, alpha: float, sort_offset: float):
    """A merged mesh with per-vertex colours (one draw instead of one per rock), its
    node ``sort_offset`` metres below the origin (see CLUTTER_SORT_OFFSET_M)."""
    pose = np.eye(4)
    pose[2, 3] = -sort_offset
    return add_node(scene, pyrender.Mesh([_primitive(
        pyrender, batch.vertices, batch.faces,
        _material(pyrender, roughness=ROCK_ROUGHNESS, alpha=alpha),
        normals=batch.normals, gain=_linear_colours(batch.colours))]), pose)


def _linear_colours(rgba8: NDArray[np.uint8]) -> NDArray[np.float32]:
    """sRGB 8-bit vertex colours ``(N, 4)`` as linear RGBA multipliers."""
    rgba = rgba8.astype(np.float32) / 255.0
    rgba[:, :3] **= DISPLAY_GAMMA
    return rgba


def _add_lights(pyrender, scene, spec: SceneSpec) -> None:
    """The sun, from a seeded direction, and the sky light from straight above."""
    _add_light(pyrender, scene, SUN_INTENSITY, sun_pose(sun_direction(spec)))
    _add_light(pyrender, scene, SKY_INTENSITY, np.eye(4))


def sun_direction(spec: SceneSpec) -> NDArray[np.float64]:
    """The unit vector the sunlight travels along (world frame, z up): from a seeded
    azimuth and an elevation in ``SUN_ELEVATION_DEG`` above the horizon."""
    sun_rng = substream(spec.seed, "sun")
    elev = math.radians(sun_rng.uniform(*SUN_ELEVATION_DEG))
    azim = sun_rng.uniform(0, 2 * np.pi)
    return -np.array([math.cos(elev) * math.sin(azim), math.cos(elev) * math.cos(azim),
                      math.sin(elev)])


def sun_pose(travel: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation whose -z axis is the unit vector ``travel`` (pyrender's lights shine
    along their node's -z): columns ``x``, ``z cross x``, ``z = -travel``, a right-handed
    frame (determinant +1)."""
    z = -np.asarray(travel, dtype=np.float64)
    x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, np.cross(z, x), z], 1)
    return check_pose(pose, "sun pose")


def _add_light(pyrender, scene, intensity: float, pose: NDArray[np.float64]) -> None:
    """A directional light of ``intensity`` shining along ``pose``'s -z axis."""
    add_node(scene, pyrender.DirectionalLight(intensity=intensity), pose)


@dataclass
class _Views:
    """What the GL passes return (pyrender's arrays: depth is planar Z, 0 for no hit)."""

    left_rgb: NDArray[np.uint8]
    left_depth: NDArray[np.float32]
    left_alpha: NDArray[np.uint8]  # node index (see _build_stage) or dot label
    right_rgb: NDArray[np.uint8]
    right_depth: NDArray[np.float32]
    segmentation: NDArray[np.uint8] | None  # SEG pass colours, when one was drawn


def _render_views(stage: _Stage, rig: VehicleRig, timings: dict | None = None, *,
                  multisample: bool = False) -> _Views:
    """Draw the passes; ``timings`` (when given) receives each pass's seconds.

    Ground truth (depth, the instance ids in the alpha, the segmentation) always comes
    from passes without multisampling, exact at the pixel centres. With ``multisample``
    the colour of each view is drawn once more, multisampled; the left view's first pass
    is then drawn flat (no lighting: its colour is not kept), which gives the depth and
    alpha of the lit pass bit for bit (the same vertex program, no face culling) in a
    quarter of the time (tests/scenes/test_render_steps.py holds it).
    """
    pyrender = load_pyrender()
    flags = pyrender.RenderFlags
    scene, cam = stage.scene, stage.camera
    r = _get_renderer(rig.camera.width, rig.camera.height)
    if multisample:
        with _timed(timings, "pass: left depth+alpha, flat"):
            left_rgba, left_depth = r.render(scene, flags.RGBA | flags.FLAT)
            left_rgb, left_alpha = split_alpha(r, left_rgba)
    else:
        with _timed(timings, "pass: left colour+depth"):
            left_rgba, left_depth = r.render(scene, flags.RGBA)
            left_rgb, left_alpha = split_alpha(r, left_rgba)
    segmentation = None
    if stage.needs_segmentation:
        with _timed(timings, "pass: left segmentation"):
            segmentation, _ = r.render(scene, flags.SEG, stage.seg_map)
    if multisample:
        with _timed(timings, "pass: left colour, multisampled"):
            left_rgb, _ = render_multisampled(r, scene, flags.NONE)
    scene.set_pose(cam, check_pose(rig.gl_pose(right=True), "right camera pose"))
    if multisample:
        with _timed(timings, "pass: right depth"):
            right_depth = r.render(scene, flags.DEPTH_ONLY)
        with _timed(timings, "pass: right colour, multisampled"):
            right_rgb, _ = render_multisampled(r, scene, flags.NONE)
    else:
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
    lin = np.take(_LINEAR_LUT, rgb)
    # Products and sums in a fixed order (a matrix product would go to BLAS, whose
    # kernels sum in an order of the CPU's choosing).
    w = LUMA_WEIGHTS
    return (lin[..., 0] * w[0] + lin[..., 1] * w[1]) + lin[..., 2] * w[2]


def _noisy(image: NDArray[np.float32], range_m: NDArray, spec: SceneSpec,
           stream: str) -> NDArray[np.float32]:
    """``image`` blurred, plus Gaussian noise of sd ``sqrt(sensor_sd**2 + (range_sd /
    R)**2)`` from the seeded ``stream``, clipped to [0, 1]."""
    n = spec.noise
    out = image
    if n.blur_sigma > 0:
        # scipy's filter (plain C, no CPU dispatch): OpenCV's rounds by the CPU's vector
        # extensions.
        out = ndi.gaussian_filter(out, n.blur_sigma, mode="nearest", truncate=4.0)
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


def _records(rig: VehicleRig, placed: list[_Placed], clutter: _Clutter,
             instance: NDArray) -> list[dict]:
    """One record per object, then one for the rocks and one for the distractors (when
    there are any)."""
    records = [p.record(rig, instance) for p in placed]
    if clutter.has_rocks:
        records.append({"id": CLUTTER_ID, "kind": "clutter",
                        "count": len(clutter.rock_diameters),
                        "ranges_m": clutter.rock_ranges.round(3).tolist(),
                        "diameters_m": clutter.rock_diameters.round(4).tolist(),
                        "pixels": int(np.count_nonzero(instance == CLUTTER_ID))})
    if clutter.distractors:
        ds = clutter.distractors
        records.append({"id": DISTRACTOR_ID, "kind": "distractors", "count": len(ds),
                        "kinds": [p.spec.kind for p in ds],
                        "lengths_m": [round(p.spec.length, 4) for p in ds],
                        "diameters_m": [round(p.spec.diameter, 4) for p in ds],
                        "ranges_m": [round(p.spec.range_m, 3) for p in ds],
                        "pixels": int(np.count_nonzero(instance == DISTRACTOR_ID))})
    return records


def render(spec: SceneSpec, *, timings: dict[str, float] | None = None) -> Frame:
    """Render ``spec``: left and right images, depth, range, disparity, masks, edges.

    Parameters
    ----------
    spec : SceneSpec
    timings : dict, optional
        When given, receives the seconds spent in each step and each GL pass (keys such
        as ``"place objects"``, ``"pass: left colour, multisampled"``), for benchmarks.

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
    views = _render_views(stage, rig, timings, multisample=spec.render.multisample)
    RENDER_COUNT += 1
    with _timed(timings, "ground truth"):
        arrays = _ground_truth(spec, rig, views, stage.alpha_ids)
        records = _records(rig, placed, clutter, arrays["instance"])
    return Frame(arrays, spec.to_dict(), _rig_record(rig), records)
