import json

import pytest

from scenes import SceneSpec, family_specs, load_frame, save_frame
from scenes.frame import Frame
from scenes.spec import substream


def test_hash_is_canonical_and_round_trips():
    spec = family_specs("table1", 3, seed=1)[2]
    again = SceneSpec.from_dict(json.loads(spec.canonical_json()))
    assert again == spec
    assert again.content_hash() == spec.content_hash()
    assert family_specs("table1", 3, seed=2)[2].content_hash() != spec.content_hash()


def test_table1_is_deterministic_and_spread():
    a, b = family_specs("table1", seed=4), family_specs("table1", seed=4)
    assert a == b and len(a) == 48
    ranges = sorted(s.objects[0].range_m for s in a)
    yaws = sorted(s.objects[0].yaw_deg for s in a)
    assert 4.0 <= ranges[0] < 5.0 and 29.0 < ranges[-1] <= 30.0
    assert yaws[0] < 5 and yaws[-1] > 175
    assert all(len(s.objects) == 1 and s.objects[0].kind == "ordnance" for s in a)


def test_substreams_are_independent_of_order():
    x = substream(3, "a").random(3)
    substream(3, "b").random(100)
    assert (substream(3, "a").random(3) == x).all()
    assert not (substream(3, "b").random(3) == x).all()


def test_frame_round_trip(tmp_path, rng):
    import numpy as np

    from scenes.frame import ARRAYS

    arrays = {k: (rng.random((4, 5)) * 3).astype(t) for k, t in ARRAYS.items()}
    arrays["depth"] = rng.uniform(1, 9, (4, 5)).astype(np.float32)
    rig = {"fx": 10.0, "fy": 10.0, "cx": 2.0, "cy": 1.5, "width": 5, "height": 4,
           "baseline": 0.3}
    frame = Frame(arrays, {"family": "x"}, rig, [{"id": 2}])
    save_frame(frame, tmp_path / "f")
    back = load_frame(tmp_path / "f.npz")
    np.testing.assert_array_equal(back.left, arrays["left"])
    np.testing.assert_allclose(back.disparity, 3.0 / arrays["depth"], rtol=1e-6)
    assert back.records == [{"id": 2}]
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind
    with pytest.raises(FileNotFoundError, match="no frame"):
        load_frame(tmp_path / "missing")
