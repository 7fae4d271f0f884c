"""Scene families: named generators of SceneSpec lists, in a plain registry.

Every family is a function ``(count, seed, *, rig=None, ...) -> list[SceneSpec]``; frame
``i`` gets its own seed from ``numpy.random.SeedSequence(seed)``, so a family and a seed
fix every frame. Every family that places terrain takes ``clutter=`` (the Golombek-Rapp
rock-covered fraction k, :mod:`scenes.terrain`; default :data:`DEFAULT_CLUTTER`,
5 %, background terrain; 0 is bare ground).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable

import numpy as np

from rangescale.camera import _integer
from scenes.meshes import ORDNANCE_PRESETS
from scenes.rig import build_rig
from scenes.spec import NoiseSpec, ObjectSpec, RigSpec, SceneSpec
from scenes.terrain import DEFAULT_CLUTTER, check_clutter

#: The ordnance sought in the Table 1 experiment (one known body, as in the paper).
TABLE1_PRESET = "small_bomb"
#: Range interval of the Table 1 frames, metres.
TABLE1_RANGES = (4.0, 30.0)
#: Clutter (Golombek-Rapp ``k``) of the Table 1 scenes: barren ground, as the paper's
#: images are, at the level calibrated on development seeds so that constant-scale rows
#: fall in the paper's regime (``scripts/calibrate_scenes.py``, record in
#: ``harness/tuning/scenes/``). The other families keep background terrain's 0.05.
TABLE1_CLUTTER = 0.02


#: Most frames one family call makes, and the largest master seed (documented bounds:
#: ``count = 10000000`` would build specs for minutes before anything else is checked).
MAX_COUNT = 10_000
MAX_SEED = 2**32 - 1


def frame_seeds(seed: int, count: int) -> list[int]:
    """Independent per-frame seeds drawn from one master seed (``0 <= seed <= MAX_SEED``,
    ``1 <= count <= MAX_COUNT``)."""
    count = _integer(count, "count", maximum=MAX_COUNT)
    seed = _integer(seed, "seed", allow_zero=True, maximum=MAX_SEED)
    return [int(s) for s in np.random.SeedSequence(seed).generate_state(count)]


#: An object's range must exceed the drop from the camera to its centre by this much
#: (metres): nearer, it would lie almost below the camera, under the bottom of the view.
NEAR_MARGIN_M = 0.5


def _fits(rig_spec: RigSpec, obj: ObjectSpec, margin: float = 8.0) -> bool:
    """Whether the object's axis end points land inside the left image (flat ground)."""
    rig = build_rig(rig_spec)
    if obj.range_m <= rig.height - obj.diameter / 2 + NEAR_MARGIN_M:
        return False
    centre = rig.ground_point(obj.range_m, obj.bearing_deg, height=obj.diameter / 2)
    az = math.radians(obj.bearing_deg + obj.yaw_deg)
    axis = 0.5 * obj.length * np.array([math.sin(az), math.cos(az), 0.0])
    return bool(rig.in_view(np.stack([centre - axis, centre + axis]), margin=margin).all())


def _place(rng: np.random.Generator, rig: RigSpec, make: Callable[[float], ObjectSpec]):
    """Draw bearings until the object fits in the view (a few tries suffice)."""
    half_fov = math.degrees(math.atan(rig.width / 2 / rig.fx))
    for _ in range(200):
        obj = make(float(rng.uniform(-0.85, 0.85) * half_fov))
        if _fits(rig, obj):
            return obj
    raise ValueError(f"cannot place {make(0.0)} inside the view")


def _name(family: str, i: int, clutter: float, default: float = DEFAULT_CLUTTER) -> str:
    """A frame's label: ``table1/07``, or ``table1-k0.19/07`` off the default clutter, so
    that frames of a clutter sweep have distinct names (and default ones keep theirs)."""
    tag = "" if clutter == default else f"-k{clutter:g}"
    return f"{family}{tag}/{i:02d}"


def _ordnance(preset: str, range_m: float, yaw: float, bearing: float, buried: float = 0.0):
    p = ORDNANCE_PRESETS[preset]
    return ObjectSpec("ordnance", p.length, p.diameter, range_m, bearing, yaw, preset, buried)


def table1(count: int = 48, seed: int = 0, *, rig: RigSpec | None = None,
           clutter: float = TABLE1_CLUTTER) -> list[SceneSpec]:
    """The paper's Table 1 set: one ordnance item per frame on gravel, among rocks and
    distractors of density ``clutter`` (see :class:`scenes.spec.SceneSpec`).

    Ranges are stratified over ``TABLE1_RANGES`` and orientations over 0-180 degrees (0 =
    pointing away along the line of sight, the worst case), paired at random; bearings
    keep the whole item in view.
    """
    rig = rig or RigSpec()
    clutter = check_clutter(clutter)
    seeds = frame_seeds(seed, count)
    rng = np.random.default_rng(seeds[0] ^ 0x7AB1E1)
    lo, hi = TABLE1_RANGES
    ranges = lo + (hi - lo) * (np.arange(count) + rng.random(count)) / count
    yaws = 180.0 * (rng.permutation(count) + rng.random(count)) / count
    specs = []
    for i, s in enumerate(seeds):
        frng = np.random.default_rng(s)
        buried = float(frng.choice([0.0, 0.0, 0.15, 0.3]))
        obj = _place(frng, rig, lambda b, i=i, buried=buried: _ordnance(
            TABLE1_PRESET, float(ranges[i]), float(yaws[i]), b, buried))
        specs.append(SceneSpec("ordnance", s, rig, objects=(obj,), clutter=clutter,
                               name=_name("table1", i, clutter, TABLE1_CLUTTER)))
    return specs


def ordnance(count: int = 8, seed: int = 0, *, rig: RigSpec | None = None,
             clutter: float = DEFAULT_CLUTTER) -> list[SceneSpec]:
    """Mixed scenes: one or two ordnance items of any preset, and sometimes a distractor
    object of its own id (an elongated rock or a stick), among rocks and distractors of
    density ``clutter``."""
    rig = rig or RigSpec()
    clutter = check_clutter(clutter)
    specs = []
    for i, s in enumerate(frame_seeds(seed, count)):
        rng = np.random.default_rng(s)
        objects = []
        for _ in range(int(rng.integers(1, 3))):
            preset = str(rng.choice(sorted(ORDNANCE_PRESETS)))
            r, yaw = float(rng.uniform(4, 30)), float(rng.uniform(0, 180))
            objects.append(_place(rng, rig, lambda b, p=preset, r=r, y=yaw: _ordnance(p, r, y, b)))
        if rng.random() < 0.5:
            kind = str(rng.choice(["elongated_rock", "stick"]))
            length = float(rng.uniform(0.8, 2.0))
            lo, hi = (0.15, 0.3) if kind == "elongated_rock" else (0.03, 0.06)
            dia = float(rng.uniform(lo, hi))
            r, yaw = float(rng.uniform(4, 25)), float(rng.uniform(0, 180))
            objects.append(_place(rng, rig, lambda b, k=kind, ln=length, d=dia, r=r, y=yaw:
                                  ObjectSpec(k, ln, d, r, b, y)))
        specs.append(SceneSpec("ordnance", s, rig, objects=tuple(objects), clutter=clutter,
                               name=_name("ordnance", i, clutter)))
    return specs


def dotplane(count: int = 4, seed: int = 0, *, rig: RigSpec | None = None,
             clutter: float | None = None) -> list[SceneSpec]:
    """The paper's Fig. 3: a warped plane of dots of one world size (6 cm radius) seen
    obliquely, with image noise of standard deviation ``0.3 / R`` (stronger near).

    The plane is bare (``clutter = 0``): ``clutter`` is accepted only as 0, so that a
    sweep over every family cannot silently put rocks on it or think it did.
    """
    if clutter is not None and check_clutter(clutter) != 0:
        raise ValueError(f"the dotplane family has no terrain clutter: `clutter` must be 0 "
                         f"or omitted, got {clutter!r}")
    rig = rig or RigSpec()
    noise = NoiseSpec(sensor_sd=0.002, range_sd=0.3, blur_sigma=0.5)
    return [SceneSpec("dotplane", s, rig, noise=noise, texture="dots", warp=0.25,
                      dot_radius=0.06, clutter=0.0, name=f"dotplane/{i:02d}")
            for i, s in enumerate(frame_seeds(seed, count))]


def rockfield(count: int = 4, seed: int = 0, *, rig: RigSpec | None = None,
              clutter: float = DEFAULT_CLUTTER, rocks: int = 220) -> list[SceneSpec]:
    """The paper's Fig. 6: ground strewn with ``rocks`` rocks of 5-40 cm (log-uniform
    sizes), for the corner experiment, on the ``clutter`` population of rocks and
    distractors."""
    rig = rig or RigSpec()
    clutter = check_clutter(clutter)
    return [SceneSpec("rockfield", s, rig, rocks=rocks, relief=0.12, clutter=clutter,
                      name=_name("rockfield", i, clutter))
            for i, s in enumerate(frame_seeds(seed, count))]


FAMILIES: dict[str, Callable[..., list[SceneSpec]]] = {
    "table1": table1,
    "ordnance": ordnance,
    "dotplane": dotplane,
    "rockfield": rockfield,
}


def family_specs(name: str, count: int | None = None, seed: int = 0, **kwargs) -> list[SceneSpec]:
    """Specs of a registered family; an unknown name lists the known ones."""
    if not isinstance(name, str):
        raise TypeError(f"the scene family must be a name, got {name!r} ({type(name).__name__})")
    if name not in FAMILIES:
        close = difflib.get_close_matches(name, FAMILIES, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"Unknown scene family {name!r}{hint}; known: {sorted(FAMILIES)}")
    fn = FAMILIES[name]
    return fn(seed=seed, **kwargs) if count is None else fn(count, seed, **kwargs)
