"""Scene specifications: frozen dataclasses with a canonical content hash.

A spec and its seed determine every byte of the frame rendered from it. Everything random
is drawn from ``numpy.random.default_rng`` seeded by the spec (or a named sub-stream of it,
see :func:`substream`), never from global state.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field

import numpy as np

from rangescale.camera import _finite, _integer
from scenes.terrain import DEFAULT_CLUTTER, check_clutter

#: Bumped whenever rendering changes what a spec produces; part of every cache key.
RENDERER_VERSION = "5"


def _number(spec, name: str, *, low: float = 0.0, allow_low: bool = False) -> None:
    """Check that ``spec.name`` is a finite real number above ``low`` (or at it, with
    ``allow_low``); ``TypeError`` / ``ValueError`` naming it otherwise."""
    v = _finite(getattr(spec, name), name)
    if v < low or (v == low and not allow_low):
        bound = "non-negative" if allow_low and low == 0 else (
            "positive" if low == 0 else f"above {low}")
        raise ValueError(f"`{name}` must be {bound}, got {v!r}")


def _count(spec, name: str, *, minimum: int = 0) -> None:
    """Check that ``spec.name`` is an integer (an integral float will do) >= ``minimum``."""
    v = _integer(getattr(spec, name), name, allow_zero=True)
    if v < minimum:
        raise ValueError(f"`{name}` must be an integer >= {minimum}, got {v!r}")


def _string(spec, name: str, *, empty: bool = True) -> None:
    v = getattr(spec, name)
    if not isinstance(v, str):
        raise TypeError(f"`{name}` must be a string, got {v!r} ({type(v).__name__})")
    if not empty and not v:
        raise ValueError(f"`{name}` must not be empty")


def _mapping(data, name: str) -> dict:
    if not isinstance(data, dict):
        raise TypeError(f"`{name}` must be a dict (a mapping of field names), got "
                        f"{type(data).__name__}")
    return data


@dataclass(frozen=True)
class RigSpec:
    """A stereo rig on a vehicle, looking forward and down at flat-ish ground.

    The world frame has z up and y forward; the left camera sits at ``(0, 0, height)``,
    pitched down by ``tilt_deg``; the right camera is ``baseline`` metres to its right.
    The default tilt keeps the horizon just out of view (the top row looks 0.35 degrees
    below it), so no ruler-straight horizon enters the edge maps: on flat ground 4-30 m
    spans rows 274-35 of 500, the bottom row sees 2.35 m.
    """

    width: int = 750
    height_px: int = 500
    fx: float = 700.0
    baseline: float = 0.3
    height: float = 1.5
    tilt_deg: float = 20.0

    def __post_init__(self) -> None:
        for name in ("width", "height_px"):
            _count(self, name, minimum=16)
        for name in ("fx", "baseline", "height"):
            _number(self, name)
        _finite(self.tilt_deg, "tilt_deg")
        half_fov = math.degrees(math.atan((self.height_px / 2) / self.fx))
        if not -90 < self.tilt_deg < 90:
            raise ValueError(f"`tilt_deg` must be in (-90, 90), got {self.tilt_deg!r}")
        if self.tilt_deg + half_fov <= 0:
            raise ValueError(f"impossible rig: with tilt_deg={self.tilt_deg} the ground is not "
                             f"in view (the bottom row looks {self.tilt_deg + half_fov:.1f} "
                             "degrees above the horizon)")


@dataclass(frozen=True)
class NoiseSpec:
    """Image noise, in linear intensity units (images are in [0, 1]).

    ``sensor_sd``: Gaussian sensor noise; ``range_sd``: extra Gaussian noise with standard
    deviation ``range_sd / R`` (R in metres; the paper's Fig. 3 noise); ``blur_sigma``: a
    Gaussian optical blur in pixels applied before the noise.
    """

    sensor_sd: float = 0.004
    range_sd: float = 0.0
    blur_sigma: float = 0.5

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _number(self, f.name, allow_low=True)


#: Anisotropic filtering levels a RenderSpec may ask for (1 is isotropic trilinear).
ANISOTROPY_LEVELS = (1, 2, 4, 8, 16)


@dataclass(frozen=True)
class RenderSpec:
    """How the renderer samples the scene: like a camera, not a texture sampler.

    ``multisample``: colour drawn with 4x multisampling, so that silhouettes are
    anti-aliased (a 6-pixel item far away no longer has jagged sides); textures are
    still sampled once per pixel, and ground truth is always drawn without it, exact at
    the pixel centres. On by default.

    ``anisotropy``: the most texture samples along a pixel's footprint (GL's anisotropic
    filtering, up to 16 on llvmpipe). With 1 (isotropic trilinear mipmaps, the default)
    the grazing ground far ahead is blurred across the rows to the footprint's long axis.
    It is off by default because llvmpipe (Mesa 22.3) makes every textured pass four to
    five times slower with it (a default frame 0.26 -> 1.3 s), and with multisampling
    too it does not finish a frame in minutes: the two cannot be combined here. Within
    the study's 4-30 m, multisampling alone gives the matcher as much of the ground as
    anisotropic filtering alone (see the README); the far horizon and the texture's
    horizontal detail are what it leaves blurred.
    """

    anisotropy: int = 1
    multisample: bool = True

    def __post_init__(self) -> None:
        v = _integer(self.anisotropy, "anisotropy")
        if v not in ANISOTROPY_LEVELS:
            raise ValueError(f"`anisotropy` must be one of {list(ANISOTROPY_LEVELS)}, got "
                             f"{self.anisotropy!r}")
        object.__setattr__(self, "anisotropy", v)
        if not isinstance(self.multisample, bool):
            raise TypeError(f"`multisample` must be true or false, got {self.multisample!r}")
        if v > 1 and self.multisample:
            raise ValueError(f"`anisotropy` = {v} with `multisample`: llvmpipe does not finish "
                             "such a frame in minutes; turn one of them off")


@dataclass(frozen=True)
class ObjectSpec:
    """One object placed on the terrain.

    Parameters
    ----------
    kind : str
        ``"ordnance"``, ``"rock"``, ``"elongated_rock"``, ``"stick"`` or ``"furrow"`` (a
        trough between low rims, ``diameter`` wide).
    preset : str
        Ordnance preset name (``scenes.meshes.ORDNANCE_PRESETS``), or "" for others.
    length, diameter : float
        Size in metres (for rocks: the longest axis and the height).
    range_m : float
        Range from the left camera centre to the object's centre.
    bearing_deg : float
        Azimuth of the object from the camera's forward direction, positive to the right.
    yaw_deg : float
        Direction of the object's long axis on the ground, relative to the camera's line of
        sight to it: 0 points straight away from the camera (the paper's worst case), 90 lies
        broadside.
    buried : float
        Fraction of the diameter sunk below the ground, in [0, 0.9].
    """

    kind: str
    length: float
    diameter: float
    range_m: float
    bearing_deg: float = 0.0
    yaw_deg: float = 90.0
    preset: str = ""
    buried: float = 0.0

    def __post_init__(self) -> None:
        _string(self, "kind")
        if self.kind not in OBJECT_KINDS:
            raise ValueError(f"Unknown object `kind` {self.kind!r}; choose one of "
                             f"{sorted(OBJECT_KINDS)}")
        _string(self, "preset")
        for name in ("length", "diameter", "range_m"):
            _number(self, name)
        for name in ("bearing_deg", "yaw_deg"):
            _finite(getattr(self, name), name)
        if not 0 <= _finite(self.buried, "buried") <= 0.9:
            raise ValueError(f"`buried` must be in [0, 0.9], got {self.buried!r}")


OBJECT_KINDS = ("ordnance", "rock", "elongated_rock", "stick", "furrow")


@dataclass(frozen=True)
class SceneSpec:
    """Everything that determines one rendered stereo frame.

    Parameters
    ----------
    family : str
        ``"ordnance"``, ``"dotplane"`` or ``"rockfield"``.
    seed : int
        Seed of every random choice in the frame (texture placement, relief, noise, ...).
    rig, noise : RigSpec, NoiseSpec
    render : RenderSpec
        How the renderer samples (anisotropic filtering, multisampling).
    objects : tuple of ObjectSpec
    relief : float
        Amplitude in metres of the terrain's gentle relief.
    texture : str
        Ground albedo: ``"gravel"`` (world-scale pebbles, cracks, colour variation) or
        ``"dots"`` (the paper's Fig. 3: dots of one world size).
    dot_radius : float
        Dot radius in metres for ``texture="dots"``.
    warp : float
        Amplitude in metres of the dot plane's warp.
    rocks : int
        Number of extra scattered rocks of 5-40 cm (log-uniform sizes), placed from the
        seed, on top of the ``clutter`` population (the rock field's corner targets).
    clutter : float
        Density of everything scattered on the ground, in [0, 1]: the Golombek-Rapp
        rock-covered fraction ``k`` (:mod:`scenes.terrain`), which sets the rocks of
        of 4 cm-1 m and, in proportion, the distractors (sticks, elongated rocks, furrows).
        0 is bare ground (the 1/f albedo and relief only). The default,
        :data:`scenes.terrain.DEFAULT_CLUTTER` = 0.05, is background terrain's.
    name : str
        Optional label (for example ``table1/07``); part of the hash.
    """

    family: str
    seed: int
    rig: RigSpec = field(default_factory=RigSpec)
    noise: NoiseSpec = field(default_factory=NoiseSpec)
    objects: tuple[ObjectSpec, ...] = ()
    relief: float = 0.08
    texture: str = "gravel"
    dot_radius: float = 0.06
    warp: float = 0.0
    rocks: int = 0
    clutter: float = DEFAULT_CLUTTER
    render: RenderSpec = field(default_factory=RenderSpec)
    name: str = ""

    def __post_init__(self) -> None:
        _string(self, "family", empty=False)
        _count(self, "seed")
        _string(self, "texture")
        if self.texture not in ("gravel", "dots"):
            raise ValueError(f"Unknown `texture` {self.texture!r}; choose 'gravel' or 'dots'")
        for name in ("relief", "dot_radius", "warp"):
            _number(self, name, allow_low=True)
        _count(self, "rocks")
        # A float, so that 0 and 0.0 hash alike.
        object.__setattr__(self, "clutter", check_clutter(self.clutter))
        _string(self, "name")
        for name, cls in (("rig", RigSpec), ("noise", NoiseSpec), ("render", RenderSpec)):
            if not isinstance(getattr(self, name), cls):
                raise TypeError(f"`{name}` must be a {cls.__name__}, got "
                                f"{type(getattr(self, name)).__name__}")
        if not isinstance(self.objects, tuple) or not all(
                isinstance(o, ObjectSpec) for o in self.objects):
            raise TypeError(f"`objects` must be a tuple of ObjectSpec, got {self.objects!r}")

    def to_dict(self) -> dict:
        """The spec as plain JSON-able data (tuples become lists)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> SceneSpec:
        """The inverse of :meth:`to_dict`; junk (not a dict, unknown or missing keys, a
        bad value) is a ``TypeError`` or ``ValueError`` that names the field."""
        d = dict(_mapping(data, "data"))
        d["rig"] = RigSpec(**_mapping(d.get("rig", {}), "rig"))
        d["noise"] = NoiseSpec(**_mapping(d.get("noise", {}), "noise"))
        d["render"] = RenderSpec(**_mapping(d.get("render", {}), "render"))
        objects = d.get("objects", ())
        if not isinstance(objects, list | tuple):
            raise TypeError(f"`objects` must be a list of dicts, got {type(objects).__name__}")
        d["objects"] = tuple(ObjectSpec(**_mapping(o, "objects[]")) for o in objects)
        return cls(**d)

    def canonical_json(self) -> str:
        """Sorted, compact JSON: equal specs give equal strings."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    def content_hash(self) -> str:
        """SHA-256 of the canonical JSON and the renderer version (hex, 16 chars)."""
        payload = f"{RENDERER_VERSION}\n{self.canonical_json()}".encode()
        return hashlib.sha256(payload).hexdigest()[:16]


def substream(seed: int, name: str) -> np.random.Generator:
    """A generator for one named use of a scene's seed (relief, rocks, noise-left, ...).

    Streams are independent of each other and of the order in which they are drawn.
    """
    key = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")
    return np.random.default_rng([int(seed), key])
