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

#: Bumped whenever rendering changes what a spec produces; part of every cache key.
RENDERER_VERSION = "3"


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
            v = getattr(self, name)
            if int(v) != v or v < 16:
                raise ValueError(f"`{name}` must be an integer >= 16, got {v!r}")
        for name in ("fx", "baseline", "height"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"`{name}` must be positive, got {v!r}")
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
            v = getattr(self, f.name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"`{f.name}` must be non-negative, got {v!r}")


@dataclass(frozen=True)
class ObjectSpec:
    """One object placed on the terrain.

    Parameters
    ----------
    kind : str
        ``"ordnance"``, ``"rock"``, ``"elongated_rock"`` or ``"stick"``.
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
        if self.kind not in OBJECT_KINDS:
            raise ValueError(f"Unknown object `kind` {self.kind!r}; choose one of "
                             f"{sorted(OBJECT_KINDS)}")
        for name in ("length", "diameter", "range_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"`{name}` must be positive, got {v!r}")
        if not 0 <= self.buried <= 0.9:
            raise ValueError(f"`buried` must be in [0, 0.9], got {self.buried!r}")


OBJECT_KINDS = ("ordnance", "rock", "elongated_rock", "stick")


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
        Number of scattered rocks added to the terrain (clutter), placed from the seed.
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
    name: str = ""

    def __post_init__(self) -> None:
        if int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"`seed` must be a non-negative integer, got {self.seed!r}")
        if self.texture not in ("gravel", "dots"):
            raise ValueError(f"Unknown `texture` {self.texture!r}; choose 'gravel' or 'dots'")
        for name in ("relief", "dot_radius", "warp"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"`{name}` must be non-negative, got {v!r}")
        if int(self.rocks) != self.rocks or self.rocks < 0:
            raise ValueError(f"`rocks` must be a non-negative integer, got {self.rocks!r}")

    def to_dict(self) -> dict:
        """The spec as plain JSON-able data (tuples become lists)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> SceneSpec:
        d = dict(data)
        d["rig"] = RigSpec(**d.get("rig", {}))
        d["noise"] = NoiseSpec(**d.get("noise", {}))
        d["objects"] = tuple(ObjectSpec(**o) for o in d.get("objects", ()))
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
