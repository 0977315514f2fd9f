"""The glTF writer's encodings (quantized rotations, per-channel keys, EXT_meshopt_compression) and the reader's
decoding of every accessor form the specification allows (normalized integers, byteStride, sparse, no bufferView)."""

from __future__ import annotations

import base64
import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from mocapcompress import conversion, kinematics
from mocapcompress import rotations as rot
from mocapcompress.errors import OptionError
from mocapcompress.model import KeyframedClip, Skeleton
from mocapcompress.testing import make_clip

pytest.importorskip("pygltflib")

from mocapcompress_gltf._container import load  # noqa: E402


def _doc(path: Path) -> dict:
    raw = path.read_bytes()
    if raw[:4] == b"glTF":
        n = int.from_bytes(raw[12:16], "little")
        return json.loads(raw[20 : 20 + n])
    return json.loads(raw)


def _world(clip, scale: float = 1.0) -> np.ndarray:
    dense = clip.sample() if isinstance(clip, KeyframedClip) else clip
    return kinematics.world_positions(dense) * scale


@pytest.fixture
def dense() -> KeyframedClip:
    """Every frame a key: what per-channel key removal has most to do on."""
    clip = make_clip(frames=120)
    return clip.keyframed(np.arange(clip.num_frames))


@pytest.fixture
def sparse() -> KeyframedClip:
    return make_clip(frames=60).keyframed([0, 5, 13, 14, 30, 44, 59])


def _height(kclip: KeyframedClip) -> float:
    return kinematics.body_height(kclip.sample()) * kclip.metadata["unit"]


def test_rotations_are_normalized_shorts_and_play_like_sample(tmp_path: Path, sparse: KeyframedClip) -> None:
    out = tmp_path / "q.glb"
    conversion.write(out, sparse, channel_tolerance=0)
    doc = _doc(out)
    anim = doc["animations"][0]
    for ch in anim["channels"]:
        acc = doc["accessors"][anim["samplers"][ch["sampler"]]["output"]]
        if ch["target"]["path"] == "rotation":
            assert acc["componentType"] == 5122 and acc["normalized"] is True
        else:
            assert acc["componentType"] == 5126 and "normalized" not in acc
    back = conversion.read(out)
    assert isinstance(back, KeyframedClip)
    np.testing.assert_array_equal(back.keys, sparse.keys)
    err = np.linalg.norm(_world(back) - _world(sparse, 0.01), axis=-1).max()
    assert err <= 1e-4 * _height(sparse)
    # 8 bytes a rotation key instead of 16
    plain = tmp_path / "f.glb"
    conversion.write(plain, sparse, channel_tolerance=0, quantize=False)
    assert out.stat().st_size < plain.stat().st_size


def test_quantized_tracks_stay_in_one_hemisphere(tmp_path: Path) -> None:
    clip = make_clip(frames=50)
    q = clip.rotations.copy()
    q[:, 1] = rot.from_euler(np.linspace(0, 350, 50)[:, None] * [0, 0, 1], "XYZ")  # a whole turn about z
    kclip = clip.__class__(clip.skeleton, clip.fps, rot.make_continuous(q, axis=0), clip.translations,
                           metadata=clip.metadata).keyframed(sorted({*range(0, 50, 7), 49}))
    out = tmp_path / "h.gltf"
    conversion.write(out, kclip, embed=True)
    asset = load(out)
    anim = asset.gltf.animations[0]
    for ch in anim.channels:
        if ch.target.path == "rotation":
            v = asset.accessor(anim.samplers[ch.sampler].output, "test")
            assert np.all(np.sum(v[1:] * v[:-1], axis=1) >= 0), ch.target.node


def test_per_channel_keys_within_tolerance(tmp_path: Path, dense: KeyframedClip) -> None:
    out, full = tmp_path / "c.glb", tmp_path / "full.glb"
    tol = 1e-2
    conversion.write(out, dense, channel_tolerance=tol)
    conversion.write(full, dense, channel_tolerance=0)
    doc = _doc(out)
    anim = doc["animations"][0]
    counts = [doc["accessors"][s["input"]]["count"] for s in anim["samplers"]]
    inputs = {s["input"] for s in anim["samplers"]}
    assert min(counts) < dense.num_keys and 1 < len(inputs) < len(anim["samplers"])  # thinned, sets shared
    assert len({s["input"] for s in _doc(full)["animations"][0]["samplers"]}) == 1
    assert out.stat().st_size < full.stat().st_size
    back = conversion.read(out)
    assert isinstance(back, KeyframedClip)
    np.testing.assert_array_equal(back.keys, dense.keys)  # the pose keys are the union over the channels
    err = np.linalg.norm(_world(back) - _world(dense, 0.01), axis=-1)
    # each channel moves its descendants by at most tol x height; errors add up along a chain
    depth = 1 + max(_depth(dense.skeleton.parents, j) for j in range(dense.num_joints))
    assert err.max() <= tol * _height(dense) * depth
    assert err.mean() <= tol * _height(dense)


def test_per_channel_keys_spend_the_playbacks_own_error(tmp_path: Path, dense: KeyframedClip) -> None:
    """A clip whose playback is already 1% of body height off on average may drop per-channel keys that
    cost up to that (THINNING_ERROR_SHARE of it), where the default 0.1% keeps more. Spent against a mean,
    a rotation's bound is its descendants' mean displacement, so it drops at least what the same bound
    held at the farthest descendant (``channel_tolerance``) drops."""
    from mocapcompress.model import MEAN_ERROR_ESTIMATE
    from mocapcompress_gltf._write import CHANNEL_TOLERANCE, THINNING_ERROR_SHARE

    estimate = 0.01
    tol = THINNING_ERROR_SHARE * estimate
    assert tol > CHANNEL_TOLERANCE
    floor, relative, fixed = tmp_path / "floor.glb", tmp_path / "rel.glb", tmp_path / "fixed.glb"
    conversion.write(floor, dense)
    conversion.write(relative, dense.with_metadata(**{MEAN_ERROR_ESTIMATE: estimate}))
    conversion.write(fixed, dense, channel_tolerance=tol)  # the same bound given outright
    assert relative.stat().st_size <= fixed.stat().st_size < floor.stat().st_size

    def track_keys(path: Path) -> int:
        doc = _doc(path)
        return sum(doc["accessors"][s["input"]]["count"] for s in doc["animations"][0]["samplers"])

    assert track_keys(relative) < track_keys(fixed) < track_keys(floor)
    back = conversion.read(relative)
    assert isinstance(back, KeyframedClip)
    err = np.linalg.norm(_world(back) - _world(dense, 0.01), axis=-1)
    assert err.mean() <= tol * _height(dense)  # on average no further off than the playback already is
    # channel_tolerance=0 keeps every pose key in every track whatever the estimate
    exact = tmp_path / "exact.glb"
    conversion.write(exact, dense.with_metadata(**{MEAN_ERROR_ESTIMATE: estimate}), channel_tolerance=0)
    assert track_keys(exact) == dense.num_keys * len(_doc(exact)["animations"][0]["samplers"])


def _targets(doc: dict) -> set[tuple[int, str]]:
    return {(c["target"]["node"], c["target"]["path"]) for c in doc["animations"][0]["channels"]}


def test_tracks_within_tolerance_of_the_node_get_no_channel(tmp_path: Path, dense: KeyframedClip) -> None:
    """A joint that barely moves (far below the channel tolerance) plays from its node's own value, as
    gltfpack drops it; one that moves past the tolerance keeps its channel; tolerance 0 keeps both."""
    q = dense.rotations.copy()
    wobble = np.linspace(0.0, 1e-3, dense.num_keys)[:, None] * [0, 0, 1]  # degrees: far below tolerance
    q[:, 3] = rot.multiply(q[:1, 3], rot.from_euler(wobble, "XYZ"))
    swing = np.linspace(0.0, 30.0, dense.num_keys)[:, None] * [0, 0, 1]
    q[:, 4] = rot.multiply(q[:1, 4], rot.from_euler(swing, "XYZ"))
    kclip = dataclasses.replace(dense, rotations=q)
    thin_out, full = tmp_path / "held.glb", tmp_path / "full.glb"
    conversion.write(thin_out, kclip)
    conversion.write(full, kclip, channel_tolerance=0)
    held, every = _targets(_doc(thin_out)), _targets(_doc(full))
    assert (3, "rotation") in every and (3, "rotation") not in held
    assert (4, "rotation") in held
    assert held < every
    back = conversion.read(thin_out)
    assert isinstance(back, KeyframedClip)
    np.testing.assert_array_equal(back.keys, kclip.keys)
    err = np.linalg.norm(_world(back) - _world(kclip, 0.01), axis=-1)
    depth = 1 + max(_depth(kclip.skeleton.parents, j) for j in range(kclip.num_joints))
    assert err.max() <= 1e-3 * _height(kclip) * depth


def test_asset_extras_record_compact_stats(tmp_path: Path, sparse: KeyframedClip) -> None:
    stats = {"method": "saliency", "unit": 0.01, "body_height": 170.123456, "mean_error": 1.23456789,
             "mean_error_cm": 1.23456789, "mean_error_pct": 0.72571, "num_keys": 7, "worst_joint": "lFoot"}
    out = tmp_path / "s.glb"
    conversion.write(out, sparse.with_metadata(**{"compress:stats": stats}))
    recorded = _doc(out)["asset"]["extras"]["compress:stats"]
    # the cm and percent forms follow from unit and body height; errors are estimates: 4 digits
    assert recorded == {"method": "saliency", "unit": 0.01, "body_height": 170.1, "mean_error": 1.235,
                        "num_keys": 7, "worst_joint": "lFoot"}


def _depth(parents: np.ndarray, j: int) -> int:
    n = 0
    while parents[j] >= 0:
        j, n = int(parents[j]), n + 1
    return n


def test_channel_tolerance_must_not_be_negative(tmp_path: Path, sparse: KeyframedClip) -> None:
    with pytest.raises(OptionError, match="channel_tolerance"):
        conversion.write(tmp_path / "n.glb", sparse, channel_tolerance=-1)


def test_cubic_stays_float(tmp_path: Path) -> None:
    from mocapcompress.compression.cubic import fit_cubic

    clip = make_clip(frames=90)
    kclip = fit_cubic(clip, np.array([0, 10, 40, 89]))
    out = tmp_path / "c.glb"
    conversion.write(out, kclip)
    doc = _doc(out)
    assert {doc["accessors"][s["output"]]["componentType"] for s in doc["animations"][0]["samplers"]} == {5126}


# --- EXT_meshopt_compression ---------------------------------------------------------------------------------

needs_meshopt = pytest.mark.skipif(importlib.util.find_spec("meshopt") is None,
                                   reason="the meshopt package (in the gltf extra) is not installed")


@needs_meshopt
@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_meshopt_layout_and_round_trip(tmp_path: Path, dense: KeyframedClip, suffix: str) -> None:
    out, plain = tmp_path / f"m{suffix}", tmp_path / "p.glb"
    conversion.write(out, dense, meshopt=True)
    conversion.write(plain, dense)
    doc = _doc(out)
    # the figure is quantized too: a player that decodes meshopt must read KHR_mesh_quantization anyway
    assert doc["extensionsUsed"] == doc["extensionsRequired"] == ["KHR_mesh_quantization", "EXT_meshopt_compression"]
    main, fallback = doc["buffers"]
    assert "uri" not in fallback and fallback["extensions"] == {"EXT_meshopt_compression": {"fallback": True}}
    assert ("uri" in main) == (suffix == ".gltf")
    filters = {}
    for v in doc["bufferViews"]:
        ext = v["extensions"]["EXT_meshopt_compression"]
        assert v["buffer"] == 1 and ext["buffer"] == 0
        assert ext["byteStride"] * ext["count"] == v["byteLength"] and ext["byteLength"] < v["byteLength"] + 64
        assert v.get("byteStride", ext["byteStride"]) == ext["byteStride"]
        filters[ext.get("filter", "NONE")] = ext["mode"]
    assert filters == {"NONE": "TRIANGLES", "QUATERNION": "ATTRIBUTES"} or "QUATERNION" in filters
    assert out.stat().st_size < plain.stat().st_size
    back, ref = conversion.read(out), conversion.read(plain)
    assert isinstance(back, KeyframedClip)
    np.testing.assert_array_equal(back.keys, ref.keys)
    err = np.linalg.norm(_world(back) - _world(dense, 0.01), axis=-1).max()
    assert err <= 2e-3 * _height(dense)


@needs_meshopt
def test_meshopt_rotation_bits_spend_each_tracks_channel_budget(tmp_path: Path, dense: KeyframedClip) -> None:
    from mocapcompress_gltf._write import (
        CHANNEL_TOLERANCE,
        MESHOPT_MIN_ROTATION_BITS,
        MESHOPT_ROTATION_BITS,
        encode,
    )

    # Every pose key kept exactly (channel_tolerance=0): 16 bits. Under the default tolerance each track's
    # filter rounds as coarsely as its own budget allows, so tracks differ in their bits.
    assert encode(dense, ".glb", meshopt=True, channel_tolerance=0)[2]["rotation_bits"] == (16, 16)
    loose, _, info = encode(dense, ".glb", meshopt=True)
    fewest, most = info["rotation_bits"]
    assert MESHOPT_MIN_ROTATION_BITS <= fewest < most < MESHOPT_ROTATION_BITS
    assert len(loose) < len(encode(dense, ".glb", meshopt=True, channel_tolerance=1e-9)[0])
    _assert_rotations_spend(tmp_path, dense, loose, CHANNEL_TOLERANCE)


def _assert_rotations_spend(tmp_path: Path, dense: KeyframedClip, data: bytes, tolerance: float) -> None:
    """Each animated rotation track of the meshopt file ``data`` is within its budget at ``tolerance``
    (a fraction of body height) at every key, and uses a good part of it rather than leaving it idle."""
    from mocapcompress_gltf import resolve_unit_scale
    from mocapcompress_gltf._write import _error, track_budgets

    out = tmp_path / "m.glb"
    out.write_bytes(data)
    back = conversion.read(out)
    animated = sorted(n for n, path in _targets(_doc(out)) if path == "rotation")
    budget = track_budgets(dense, resolve_unit_scale(dense)[0], tolerance)["rotation"][animated]
    exact = dense.rotations / np.linalg.norm(dense.rotations, axis=-1, keepdims=True)
    err = _error(exact[:, animated], back.rotations[:, animated], True).max(axis=0)
    assert np.all(err <= budget * (1 + 1e-6)), (err / budget).max()
    assert (err / budget).max() > 0.25


@needs_meshopt
def test_meshopt_rounding_takes_a_share_of_the_playbacks_own_error(tmp_path: Path, dense: KeyframedClip) -> None:
    from mocapcompress.model import MEAN_ERROR_ESTIMATE
    from mocapcompress_gltf._write import (
        CHANNEL_TOLERANCE,
        MESHOPT_ERROR_SHARE,
        encode,
        error_tolerance,
    )

    # no estimate (a clip from a file), a broken one, or one below the floor: channel_tolerance
    assert error_tolerance(dense, CHANNEL_TOLERANCE, MESHOPT_ERROR_SHARE) == CHANNEL_TOLERANCE
    for bad in (float("nan"), -1.0, "2%", 0.1 * CHANNEL_TOLERANCE / MESHOPT_ERROR_SHARE):
        with_bad = dense.with_metadata(**{MEAN_ERROR_ESTIMATE: bad})
        assert error_tolerance(with_bad, CHANNEL_TOLERANCE, MESHOPT_ERROR_SHARE) == CHANNEL_TOLERANCE
    played_off = dense.with_metadata(**{MEAN_ERROR_ESTIMATE: 0.05})  # 5% of body height off on average
    tol = error_tolerance(played_off, CHANNEL_TOLERANCE, MESHOPT_ERROR_SHARE)
    assert tol == pytest.approx(MESHOPT_ERROR_SHARE * 0.05) and tol > CHANNEL_TOLERANCE

    tight, _, tight_info = encode(dense, ".glb", meshopt=True)
    loose, _, loose_info = encode(played_off, ".glb", meshopt=True)
    assert len(loose) < len(tight)
    assert loose_info["rotation_bits"][1] < tight_info["rotation_bits"][1]
    # with channel_tolerance=0 every key stays exact whatever the estimate
    assert encode(played_off, ".glb", meshopt=True, channel_tolerance=0)[2]["rotation_bits"] == (16, 16)
    _assert_rotations_spend(tmp_path, dense, loose, tol)


def _filters(path: Path) -> set[str]:
    return {v["extensions"]["EXT_meshopt_compression"].get("filter", "NONE") for v in _doc(path)["bufferViews"]}


@needs_meshopt
def test_meshopt_scales_spend_their_whole_budget_in_the_exponential_filter(tmp_path: Path,
                                                                          dense: KeyframedClip) -> None:
    from mocapcompress_gltf import resolve_unit_scale
    from mocapcompress_gltf._write import CHANNEL_TOLERANCE, track_budgets

    F, J = dense.num_keys, dense.num_joints
    scales = np.ones((F, J, 3))
    scales[:, 2] += 0.2 * np.sin(np.linspace(0, 6, F))[:, None]  # one joint breathes by 20%
    clip = dataclasses.replace(dense, scales=scales)
    out = tmp_path / "s.glb"
    conversion.write(out, clip, meshopt=True)
    assert "EXPONENTIAL" in _filters(out)
    assert (2, "scale") in _targets(_doc(out))
    budget = track_budgets(clip, resolve_unit_scale(clip)[0], CHANNEL_TOLERANCE)["scale"][2]
    back = conversion.read(out)
    assert back.scales is not None
    err = np.linalg.norm(back.scales[:, 2] - scales[:, 2], axis=-1).max()
    # a scale's budget already charges its lever (like a rotation's): the rounding may take all of it
    assert 0.25 * budget < err <= budget * (1 + 1e-6), err / budget


@needs_meshopt
def test_meshopt_keeps_tiny_tracks_unfiltered_when_the_filter_saves_less_than_its_json(tmp_path: Path) -> None:
    short = make_clip(frames=3).keyframed([0, 1, 2])  # three keys: the filter saves less than its JSON
    out = tmp_path / "t.glb"
    conversion.write(out, short, meshopt=True)
    assert (0, "translation") in _targets(_doc(out))
    assert "EXPONENTIAL" not in _filters(out)


def test_meshopt_order_keeps_every_triangle_of_a_scrambled_mesh() -> None:
    """reorderMesh's vertex order taken the right way round on a mesh whose remap is no involution (the
    shared figures' remaps only swap vertices within a bone, so they cannot tell a remap from its inverse)."""
    pytest.importorskip("meshopt")
    from mocapcompress_gltf._write import _meshopt_order

    rng = np.random.default_rng(7)
    n = 6  # a 6 x 6 grid of quads, vertices and triangles shuffled
    grid = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2)
    at = {tuple(p): i for i, p in enumerate(grid)}
    tris = np.array([t for x in range(n - 1) for y in range(n - 1)
                     for t in ([at[x, y], at[x + 1, y], at[x + 1, y + 1]], [at[x, y], at[x + 1, y + 1], at[x, y + 1]])])
    perm = rng.permutation(len(grid))
    points = np.c_[grid, np.zeros(len(grid))][perm].astype(np.float64)
    tris = np.argsort(perm)[tris][rng.permutation(len(tris))]
    owners = np.arange(len(grid))[perm] % 5
    qpos = (points * 100).astype(np.uint16)
    p2, o2, t2, q2 = _meshopt_order(points, owners, tris, qpos)
    assert q2 is not None

    def corners(p: np.ndarray, o: np.ndarray, q: np.ndarray, t: np.ndarray) -> set[tuple]:
        """Each triangle's corners (position, owner, quantized position) from its smallest on: a
        rotation of the corners compares equal, a flipped winding does not."""
        out = set()
        for tri in np.c_[p, o, q][t]:  # (3, 7) a triangle
            first = min(range(3), key=lambda i, tri=tri: tuple(tri[i]))
            out.add(tuple(map(tuple, np.roll(tri, -first, axis=0))))
        return out

    assert corners(p2, o2, q2, t2) == corners(points, owners, qpos, tris)
    assert not np.array_equal(p2, points)  # reordered


@needs_meshopt
def test_meshopt_translations_spend_their_budget_in_the_exponential_filter(tmp_path: Path,
                                                                          dense: KeyframedClip) -> None:
    from mocapcompress_gltf import resolve_unit_scale
    from mocapcompress_gltf._write import CHANNEL_TOLERANCE, track_budgets

    loose, exact = tmp_path / "m.glb", tmp_path / "x.glb"
    conversion.write(loose, dense, meshopt=True)
    conversion.write(exact, dense, meshopt=True, channel_tolerance=0)

    # every pose key exact (channel_tolerance=0): no lossy filter on the translations
    assert "EXPONENTIAL" in _filters(loose) and "EXPONENTIAL" not in _filters(exact)
    scale = resolve_unit_scale(dense)[0]
    moved = sorted(n for n, path in _targets(_doc(loose)) if path == "translation")
    assert moved
    want = dense.translations[:, moved] * scale
    # a translation's rounding moves every joint below it by its whole length: a quarter of its budget
    budget = track_budgets(dense, scale, CHANNEL_TOLERANCE)["translation"][moved] * 0.25
    err = np.linalg.norm(conversion.read(loose).translations[:, moved] - want, axis=-1).max(axis=0)
    assert np.all(err <= budget * (1 + 1e-6)), (err / budget).max()
    assert (err / budget).max() > 0.25  # rounded as coarsely as the budget allows, not kept whole
    np.testing.assert_allclose(conversion.read(exact).translations[:, moved], want, rtol=1e-6, atol=1e-7)


@needs_meshopt
def test_meshopt_figure_is_the_quantized_figure_in_the_codecs_order(tmp_path: Path, sparse: KeyframedClip) -> None:
    """meshopt files reorder the figure for the index codec (meshoptimizer's reorderMesh): every
    triangle keeps its corners (position, joint) and winding, and the index list packs smaller."""
    import meshopt

    def figure(path: Path) -> tuple[list[tuple], np.ndarray, dict]:
        asset, doc = load(path), _doc(path)
        prim = doc["meshes"][0]["primitives"][0]
        pos = asset.accessor(prim["attributes"]["POSITION"], "test")
        joint = asset.accessor(prim["attributes"]["JOINTS_0"], "test")[:, :1]
        indices = asset.accessor(prim["indices"], "test").astype(np.int64)
        tris = np.concatenate([pos, joint], axis=1)[indices].reshape(-1, 3, 4)
        # each triangle from its smallest corner on: a rotation of its corners compares equal, a flip not
        first = [min(range(3), key=lambda i, t=t: tuple(t[i])) for t in tris]
        rolled = [tuple(map(tuple, np.roll(t, -f, axis=0))) for t, f in zip(tris, first, strict=True)]
        view = doc["bufferViews"][doc["accessors"][prim["indices"]]["bufferView"]]
        return rolled, indices, view

    quantized, packed = tmp_path / "q.glb", tmp_path / "m.glb"
    conversion.write(quantized, sparse, mesh_quantization=True)
    conversion.write(packed, sparse, meshopt=True)
    (a, plain_order, _), (b, _, view) = figure(quantized), figure(packed)
    assert len(a) == len(b) == len(set(a)) and set(a) == set(b)
    assert a != b  # reordered
    unordered = meshopt.encode_gltf_buffer(plain_order.astype(np.uint16), "TRIANGLES")
    assert view["extensions"]["EXT_meshopt_compression"]["byteLength"] < len(unordered)


@needs_meshopt
def test_meshopt_float_rotations_have_no_filter(tmp_path: Path, sparse: KeyframedClip) -> None:
    out = tmp_path / "f.glb"
    conversion.write(out, sparse, meshopt=True, quantize=False, channel_tolerance=0)
    doc = _doc(out)
    assert all("filter" not in v["extensions"]["EXT_meshopt_compression"] for v in doc["bufferViews"])
    back = conversion.read(out)
    np.testing.assert_allclose(back.rotations, sparse.rotations, atol=1e-6)


@needs_meshopt
def test_convert_meshopt_glb_to_bvh(tmp_path: Path, sparse: KeyframedClip) -> None:
    out = tmp_path / "m.glb"
    conversion.write(out, sparse, meshopt=True)
    conversion.convert(out, tmp_path / "m.bvh")
    assert (tmp_path / "m.bvh").stat().st_size > 0


# --- accessor forms the reader decodes --------------------------------------------------------------------


def _with_accessors(tmp_path: Path, sparse: KeyframedClip, data: bytes, accessors: list[dict],
                    views: list[dict]) -> tuple[Path, int, int]:
    """A written .gltf (embedded) with ``data`` appended to its buffer, ``views`` (byteOffset relative to
    ``data``) and ``accessors`` (bufferView relative to ``views``) added; their first indices."""
    out = tmp_path / "a.gltf"
    conversion.write(out, sparse, embed=True, quantize=False, channel_tolerance=0)
    doc = json.loads(out.read_text())
    blob = base64.b64decode(doc["buffers"][0]["uri"].partition(",")[2])
    base = len(blob) + (-len(blob) % 4)
    blob = blob + b"\0" * (base - len(blob)) + data
    doc["buffers"][0] = {"byteLength": len(blob),
                         "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}
    v0, a0 = len(doc["bufferViews"]), len(doc["accessors"])
    for v in views:
        doc["bufferViews"].append({**v, "buffer": 0, "byteOffset": base + v.get("byteOffset", 0)})
    for a in accessors:
        a = dict(a)
        if "bufferView" in a:
            a["bufferView"] += v0
        for part in ("indices", "values"):
            if "sparse" in a:
                a["sparse"] = {**a["sparse"], part: {**a["sparse"][part],
                                                     "bufferView": a["sparse"][part]["bufferView"] + v0}}
        doc["accessors"].append(a)
    out.write_text(json.dumps(doc))
    return out, v0, a0


@pytest.mark.parametrize("ctype, dtype, scale", [(5120, np.int8, 127), (5121, np.uint8, 255),
                                                 (5122, np.int16, 32767), (5123, np.uint16, 65535)])
def test_normalized_integers_decode_by_the_spec(tmp_path: Path, sparse: KeyframedClip, ctype: int, dtype,
                                                scale: int) -> None:
    info = np.iinfo(dtype)
    raw = np.array([[info.min, 0, info.max, 1], [info.max, info.max // 2, 0, 0]], dtype)
    out, _, a0 = _with_accessors(tmp_path, sparse, raw.tobytes() + b"\0" * (-raw.nbytes % 4),
                                 [{"bufferView": 0, "componentType": ctype, "normalized": True, "count": 2,
                                   "type": "VEC4"}], [{"byteLength": raw.nbytes}])
    got = load(out).accessor(a0, "test")
    # glTF 2.0 3.11: unsigned f = c / (2^n - 1); signed f = max(c / (2^(n-1) - 1), -1)
    np.testing.assert_allclose(got, np.maximum(raw / scale, -1.0), rtol=0, atol=0)


def test_normalized_byte_rotation_output_plays(tmp_path: Path, sparse: KeyframedClip) -> None:
    """A rotation sampler whose output is normalized signed bytes (allowed for rotations) reads as its decoded keys."""
    out = tmp_path / "b.gltf"
    conversion.write(out, sparse, embed=True, quantize=False, channel_tolerance=0)
    doc = json.loads(out.read_text())
    anim = doc["animations"][0]
    ch = next(c for c in anim["channels"] if c["target"]["path"] == "rotation")
    acc = doc["accessors"][anim["samplers"][ch["sampler"]]["output"]]
    q = load(out).accessor(anim["samplers"][ch["sampler"]]["output"], "test")
    c = np.round(q * 127).astype(np.int8)
    out2, _, a0 = _with_accessors(tmp_path, sparse, c.tobytes() + b"\0" * (-c.nbytes % 4),
                                  [{"bufferView": 0, "componentType": 5120, "normalized": True,
                                    "count": acc["count"], "type": "VEC4"}], [{"byteLength": c.nbytes}])
    doc = json.loads(out2.read_text())
    doc["animations"][0]["samplers"][ch["sampler"]]["output"] = a0
    out2.write_text(json.dumps(doc))
    back = conversion.read(out2)
    j = ch["target"]["node"]
    expect = rot.normalize(np.maximum(c / 127.0, -1.0))
    sign = np.where(np.sum(back.rotations[:, j] * expect, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(back.rotations[:, j] * sign, expect, atol=1e-12)


def test_strided_sparse_and_implicit_accessors(tmp_path: Path, sparse: KeyframedClip) -> None:
    vals = np.arange(12, dtype=np.float32).reshape(4, 3)
    strided = np.zeros((4, 4), np.float32)
    strided[:, :3] = vals  # VEC3 elements 16 bytes apart
    idx = np.array([1, 3], np.uint16)
    sub = np.array([[-1, -2, -3], [-4, -5, -6]], np.float32)
    data = strided.tobytes() + idx.tobytes() + sub.tobytes()
    views = [{"byteLength": 64, "byteStride": 16}, {"byteOffset": 64, "byteLength": 4},
             {"byteOffset": 68, "byteLength": 24}]
    sp = {"count": 2, "indices": {"bufferView": 1, "componentType": 5123}, "values": {"bufferView": 2}}
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
        {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "sparse": sp},
        {"componentType": 5126, "count": 4, "type": "VEC3"},  # no bufferView: zeros
        {"componentType": 5126, "count": 4, "type": "VEC3", "sparse": sp},  # zeros, then the substitutions
    ]
    out, _, a0 = _with_accessors(tmp_path, sparse, data, accessors, views)
    asset = load(out)
    np.testing.assert_array_equal(asset.accessor(a0, "t"), vals)
    expect = vals.copy()
    expect[[1, 3]] = sub
    np.testing.assert_array_equal(asset.accessor(a0 + 1, "t"), expect)
    np.testing.assert_array_equal(asset.accessor(a0 + 2, "t"), np.zeros((4, 3)))
    zeros = np.zeros((4, 3))
    zeros[[1, 3]] = sub
    np.testing.assert_array_equal(asset.accessor(a0 + 3, "t"), zeros)


def test_rotation_error_is_the_angle_whatever_the_norm() -> None:
    from mocapcompress_gltf._write import _error

    q = rot.from_euler(np.array([[10.0, -20.0, 30.0]]), "ZYX")
    turned = rot.multiply(q, rot.from_euler(np.array([[0.0, 0.0, 0.5]]), "ZYX"))
    # a decoded short is unit to ~2e-5: that is no turn (the dot product alone would say 0.4 degrees)
    assert _error(q, q * (1 - 2e-5), True)[0] < 1e-7
    np.testing.assert_allclose(_error(q, turned * (1 + 3e-5), True), np.sin(np.radians(0.5) / 2), rtol=1e-6)


def test_thin_drops_every_key_a_straight_track_does_not_need() -> None:
    """A track moving at constant speed needs only its ends; equal costs along it do not serialise the rounds."""
    from mocapcompress_gltf._write import thin

    K = 1000
    frames = np.arange(K, dtype=np.float64)
    line = np.zeros((K, 2, 3))
    line[:, 0, 0] = frames * 0.01  # straight: every interior key costs exactly 0
    line[:, 1, 1] = np.sin(frames / 50)  # curved: keeps keys, fewer than all
    kept = thin(frames, line, line, np.array([1e-6, 1e-3]), rotation=False)
    assert kept[:, 0].sum() == 2 and kept[[0, -1], 0].all()
    assert 2 < kept[:, 1].sum() < K // 4
    # within budget at every key
    from mocapcompress_gltf._write import _track_error

    assert np.all(_track_error(frames, line, line, kept, False) <= [1e-6, 1e-3])
    # budget 0 keeps everything
    assert thin(frames, line, line, np.zeros(2), rotation=False).all()


@pytest.mark.parametrize("rotation", [True, False])
def test_thinning_costs_on_a_subset_of_pairs_are_the_grids_bits(rotation: bool) -> None:
    """A thinning round interpolates only the (key, joint) pairs whose cost it reads: each value must be
    the one the whole (K, J) grid gives, to the bit, or a subset would thin differently."""
    from mocapcompress_gltf._write import _error, _interp, _interp_at

    rng = np.random.default_rng(3)
    K, J = 400, 7
    frames = np.cumsum(rng.integers(1, 9, K)).astype(np.float64)
    if rotation:
        values = rot.normalize(rng.normal(size=(K, J, 4)))
        ref = rot.normalize(values + rng.normal(scale=1e-3, size=values.shape))
    else:
        values = rng.normal(size=(K, J, 3))
        ref = values + rng.normal(scale=1e-3, size=values.shape)
    lo = np.maximum(np.arange(K)[:, None] - rng.integers(1, 4, (K, J)), 0)
    hi = np.minimum(np.arange(K)[:, None] + rng.integers(1, 4, (K, J)), K - 1)
    grid = _interp(frames, values, lo, hi, rotation)
    grid_err = _error(ref, grid, rotation)
    k, j = np.nonzero(rng.random((K, J)) < 0.3)
    sub = _interp_at(frames, values, k, j, lo[k, j], hi[k, j], rotation)
    assert np.array_equal(sub, grid[k, j])
    assert np.array_equal(_error(ref[k, j], sub, rotation), grid_err[k, j])


@pytest.mark.parametrize("rotation", [True, False])
def test_first_thinning_round_on_slices_is_the_pairwise_bits(rotation: bool) -> None:
    """While every key is kept, the round's costs come from contiguous slices: each must be the error of
    interpolating its two neighbours across it as the pairwise path computes it, to the bit."""
    from mocapcompress_gltf._write import _error, _first_costs, _interp_at

    rng = np.random.default_rng(5)
    K, J = 300, 6
    frames = np.cumsum(rng.integers(1, 9, K)).astype(np.float64)
    C = 4 if rotation else 3
    stored = rng.normal(size=(K, J, C))
    stored = rot.normalize(stored) if rotation else stored
    ref = stored + rng.normal(scale=1e-3, size=stored.shape)
    k, j = (a.ravel() for a in np.meshgrid(np.arange(1, K - 1), np.arange(J), indexing="ij"))
    want = _error(ref[k, j], _interp_at(frames, stored, k, j, k - 1, k + 1, rotation), rotation)
    got = _first_costs(frames, ref, stored, rotation)
    assert np.array_equal(got[1:-1].ravel(), want)
    assert not got[[0, -1]].any()


@pytest.mark.parametrize("rotation", [True, False])
def test_thinning_keeps_only_the_costs_a_round_did_not_change(rotation: bool) -> None:
    """Each round measures again only the neighbours of the keys the last one dropped: the kept keys
    must be those of measuring every key in every round."""
    from mocapcompress_gltf._write import _thin_round, thin

    rng = np.random.default_rng(8)
    K, J = 600, 5
    frames = np.cumsum(rng.integers(1, 4, K)).astype(np.float64)
    walk = np.cumsum(rng.normal(scale=0.02, size=(K, J, 4 if rotation else 3)), axis=0)
    stored = rot.normalize(walk + [0, 0, 0, 3.0]) if rotation else walk
    budget = np.array([1e-4, 1e-3, 3e-3, 1e-2, 3e-2])

    want = np.ones((K, J), bool)
    rounds = 0
    while True:  # every key measured in every round
        lost = _thin_round(frames, stored, stored, budget, want, rotation, np.zeros((K, J)), np.ones((K, J), bool))
        rounds += 1
        if not lost.any():
            break
    assert rounds > 3  # several rounds, so stale costs are reused
    assert np.array_equal(thin(frames, stored, stored, budget, rotation), want)


def test_key_set_sharing_merges_as_the_whole_count_does() -> None:
    """Merging updates the shared-key counts of the merged set only; the merges must be those of counting
    every pair of sets afresh after each merge (the greedy order and ties included)."""
    from mocapcompress_gltf._write import _TIME_ACCESSOR_JSON, _share_key_sets

    rng = np.random.default_rng(11)
    K, J = 120, 24
    kept = {"rotation": rng.random((K, J)) < rng.uniform(0.3, 0.95, J), "translation": rng.random((K, 2)) < 0.8}
    joints = {"rotation": list(range(J)), "translation": [0, 1]}
    elem = {"rotation": 8, "translation": 12}

    def reference(kept: dict) -> dict:
        sets = [(p, j, kept[p][:, j].copy()) for p in kept for j in joints[p]]
        groups = [[(p, j)] for p, j, _ in sets]
        masks = [m for _, _, m in sets]
        rows = [float(elem[p]) for p, _, _ in sets]
        # identical masks start as one group, as the writer does
        i = 0
        while i < len(masks):
            for g in range(i):
                if np.array_equal(masks[g], masks[i]):
                    groups[g] += groups.pop(i)
                    rows[g] += rows.pop(i)
                    masks.pop(i)
                    break
            else:
                i += 1
        while len(masks) > 1:
            best = None
            for a in range(len(masks)):
                for b in range(len(masks)):
                    if a == b:
                        continue
                    n_a, n_b, n_u = masks[a].sum(), masks[b].sum(), (masks[a] | masks[b]).sum()
                    delta = (n_u * (rows[a] + rows[b] + 4) - n_a * (rows[a] + 4) - n_b * (rows[b] + 4)
                             - _TIME_ACCESSOR_JSON)
                    if best is None or delta < best[0]:
                        best = (delta, a, b)
            assert best is not None
            if not best[0] < 0:
                break
            _, a, b = best
            masks[a] = masks[a] | masks[b]
            rows[a] += rows[b]
            groups[a] += groups[b]
            del masks[b], rows[b], groups[b]
        out = {p: v.copy() for p, v in kept.items()}
        for m, g in zip(masks, groups, strict=True):
            for p, j in g:
                out[p][:, j] = m
        return out

    want = reference(kept)
    got = {p: v.copy() for p, v in kept.items()}
    _share_key_sets(got, joints, elem)
    for p in kept:
        assert np.array_equal(got[p], want[p]), p
    assert len({got[p][:, j].tobytes() for p in got for j in joints[p]}) < J  # it merged something


@pytest.mark.parametrize("rotation", [True, False])
def test_set_fits_are_each_sets_track_error_within_budget(rotation: bool) -> None:
    """Every track on many key sets at once, interpolating only the keys a set leaves out, window by
    window: whether each is within its budget as measuring each set on its own, every key included,
    says; a pair left out is not a fit."""
    from mocapcompress_gltf import _write
    from mocapcompress_gltf._write import _error, _track_error, set_fits

    rng = np.random.default_rng(21)
    K, n = 700, 6  # several windows of time
    assert K > 2 * _write._SET_WINDOW
    frames = np.cumsum(rng.integers(1, 6, K)).astype(np.float64)
    walk = np.cumsum(rng.normal(scale=0.05, size=(K, n, 4 if rotation else 3)), axis=0)
    stored = rot.normalize(walk + [0, 0, 0, 2.0]) if rotation else walk
    ref = stored + rng.normal(scale=1e-4, size=stored.shape)
    sets = rng.random((40, K)) < rng.uniform(0.3, 0.99, (40, 1))
    sets[:, [0, -1]] = True
    sets[-1] = True  # every key
    err = np.array([_track_error(frames, ref, stored, np.repeat(m[:, None], n, axis=1), rotation) for m in sets])
    budget = np.quantile(err, 0.4, axis=0)  # some sets fit each track, some do not
    # ... above what every set is off by at the keys it holds, which set_fits does not measure
    assert np.all(_error(ref, stored, rotation).max(axis=0) < budget)
    got = set_fits(frames, ref, stored, sets, rotation, budget)
    assert np.array_equal(got, err <= budget * (1 + 1e-9))
    assert 0 < got.sum() < got.size and got[-1].all()
    pairs = rng.random(got.shape) < 0.5
    assert np.array_equal(set_fits(frames, ref, stored, sets, rotation, budget, pairs=pairs), got & pairs)
    # The screen from one-key costs marks only pairs that do not fit, and some of them.
    from mocapcompress_gltf._write import _first_costs, surely_off

    off = surely_off((_first_costs(frames, ref, stored, rotation) > budget).T, sets).T  # (S, n)
    assert off.any() and not np.any(off & got)


def test_a_shared_set_is_thinned_as_its_most_demanding_track_is_alone() -> None:
    """Thinned together, a straight track (which needs two keys) and a curved one keep what the curved one
    keeps alone; every member stays within its budget on the result, a subset of the set given."""
    from mocapcompress_gltf._write import _track_error, thin, thin_together

    K = 300
    frames = np.arange(K, dtype=np.float64)
    line = np.zeros((K, 2, 3))
    line[:, 0, 0] = frames * 0.01
    line[:, 1, 1] = np.sin(frames / 30)
    budgets = {"translation": np.array([1e-3, 1e-3])}
    values = {"translation": line}
    alone = thin(frames, line, line, budgets["translation"], rotation=False)
    both = thin_together(frames, values, values, budgets, [("translation", 0), ("translation", 1)], np.ones(K, bool))
    assert np.array_equal(both, alone[:, 1])
    start = alone[:, 1] | (np.arange(K) % 7 == 0)  # a union with keys neither needs
    again = thin_together(frames, values, values, budgets, [("translation", 0), ("translation", 1)], start)
    assert not np.any(again & ~start) and again.sum() < start.sum()
    err = _track_error(frames, line, line, np.repeat(again[:, None], 2, axis=1), False)
    assert np.all(err <= budgets["translation"])


def test_a_shared_set_holds_every_path_of_its_tracks() -> None:
    """Thinned together, a rotation track turning at constant speed (two keys do) and a curved
    translation track keep what the translation keeps alone, and the other way round: each path's
    tracks count."""
    from mocapcompress_gltf._write import thin, thin_together

    K = 200
    frames = np.arange(K, dtype=np.float64)
    angle = frames / K
    spin = np.zeros((K, 1, 4))
    spin[..., 0, 2], spin[..., 0, 3] = np.sin(angle / 2), np.cos(angle / 2)
    curve = np.zeros((K, 1, 3))
    curve[:, 0, 1] = np.sin(frames / 20)
    values = {"rotation": spin, "translation": curve}
    budgets = {"rotation": np.array([1e-4]), "translation": np.array([1e-3])}
    members = [("rotation", 0), ("translation", 0)]
    both = thin_together(frames, values, values, budgets, members, np.ones(K, bool))
    assert np.array_equal(both, thin(frames, curve, curve, budgets["translation"], rotation=False)[:, 0])
    # now the rotation is the curved one
    spin[:, 0, 2], spin[:, 0, 3] = np.sin(np.sin(frames / 20) / 2), np.cos(np.sin(frames / 20) / 2)
    curve[:, 0, 1] = frames * 0.01
    both = thin_together(frames, values, values, budgets, members, np.ones(K, bool))
    assert np.array_equal(both, thin(frames, spin, spin, budgets["rotation"], rotation=True)[:, 0])
    assert 2 < both.sum() < K


def test_pose_keys_no_track_needs_go_to_one_track_not_a_whole_set() -> None:
    """Four joints turning at constant speed need only their first and last keys; the 28 keys between
    stay in the file (the keys read back are the pose keys) in one track, the cheapest place, not in
    every track of the set the four share."""
    from mocapcompress_gltf._write import channel_keys

    K, J = 30, 4
    keys = np.arange(K) * 4
    angle = np.linspace(0, 1.2, K)[:, None] * (1 + np.arange(J))[None, :] * 0.3
    q = np.zeros((K, J, 4))
    q[..., 0], q[..., 3] = np.sin(angle / 2), np.cos(angle / 2)
    skeleton = Skeleton(tuple(f"j{i}" for i in range(J)), np.arange(-1, J - 1), np.zeros((J, 3)))
    kclip = KeyframedClip(skeleton, 30.0, int(keys[-1]) + 1, keys, q, np.zeros((K, J, 3)))
    got = channel_keys(kclip, {"rotation": np.full(J, 1e-3)}, {"rotation": q}, {"rotation": q},
                       {"rotation": list(range(J))}, {"rotation": 8})["rotation"]
    assert sorted(got.sum(axis=0).tolist()) == [2, 2, 2, K]
    assert got.any(axis=1).all()


def test_pose_keys_no_track_needs_go_to_the_cheapest_place_that_keeps_the_budgets() -> None:
    """Of the places the left-over pose keys can go (one track alone, or a whole shared set), the cheapest
    whose tracks stay within budget; with none, every key for one track."""
    from mocapcompress_gltf._write import _hold_pose_keys

    K, T = 30, 4
    final = np.zeros((T, K), bool)
    final[:, [0, -1]] = True
    group = np.zeros(T, np.int64)  # all four share {first, last}
    missing = ~final[0]
    elem = np.full(T, 8.0)
    got = _hold_pose_keys(final, group, missing, elem, lambda rows, new: True)
    assert got.sum(axis=1).tolist() == [K, 2, 2, 2]  # one track alone: 444 bytes, the set: 1,008
    got = _hold_pose_keys(final, group, missing, elem, lambda rows, new: 0 not in rows)
    assert got.sum(axis=1).tolist() == [2, K, 2, 2]
    got = _hold_pose_keys(final, group, missing, elem, lambda rows, new: len(rows) == T)
    assert got.sum(axis=1).tolist() == [K, K, K, K]
    got = _hold_pose_keys(final, group, missing, elem, lambda rows, new: False)
    assert got.sum(axis=1).tolist() == [K, 2, 2, 2] and got.any(axis=0).all()


def test_key_set_choice_opens_a_set_where_it_saves_bytes_and_only_there() -> None:
    """Three tracks that fit a 30-key set move there from the every-key set one track needs (saving 720
    bytes of output for a 220-byte time accessor); at a byte a key the move would cost more than it saves."""
    from mocapcompress_gltf._write import _TIME_ACCESSOR_JSON, choose_key_sets

    K = 60
    half = np.zeros(K, bool)
    half[::2] = True
    half[-1] = True
    candidates = np.array([half, np.ones(K, bool)])
    fits = np.array([[False, True], [True, True], [True, True], [True, True]])
    start = np.array([1, 1, 1, 1])
    assert list(choose_key_sets(candidates, fits, np.full(4, 8.0), start)) == [1, 0, 0, 0]
    assert _TIME_ACCESSOR_JSON + 4 * half.sum() > 3 * (K - half.sum()) * 1.0
    assert list(choose_key_sets(candidates, fits, np.full(4, 1.0), start)) == [1, 1, 1, 1]
    # ... and closes a set whose tracks are cheaper on one already open
    candidates = np.array([half, half | (np.arange(K) == 1), np.ones(K, bool)])
    fits = np.array([[True, True, True], [False, True, True], [True, True, True]])
    got = choose_key_sets(candidates, fits, np.full(3, 8.0), np.array([0, 1, 2]))
    assert len(set(got.tolist())) == 1 and got[0] == 1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_channel_keys_cost_less_than_greedy_sharing_and_hold_every_budget(seed: int) -> None:
    """On tracks of many smoothness levels (one needs every key, as the pose keys' most salient joint
    does), the chosen key sets cost less than greedy sharing alone leaves (a time accessor per set, every
    track's keys; a track its union leaves over budget on every key), and each track stays within its
    budget."""
    from mocapcompress_gltf._write import _TIME_ACCESSOR_JSON, _share_key_sets, _track_error, channel_keys, thin

    rng = np.random.default_rng(seed)
    K, J, budget = 150, 20, 1e-2
    frames = np.r_[0, np.cumsum(rng.integers(1, 8, K - 1))].astype(np.float64)
    rough = rng.uniform(0.002, 0.03, J)[None, :, None]
    walk = 0.2 * np.cumsum(np.cumsum(rng.normal(size=(K, J, 4)) * rough, axis=0), axis=0)
    walk[:, 0] = rng.normal(size=(K, 4))  # needs every key
    q = rot.normalize(walk + [0, 0, 0, 2.0])
    skeleton = Skeleton(tuple(f"j{i}" for i in range(J)), np.arange(-1, J - 1), np.zeros((J, 3)))
    kclip = KeyframedClip(skeleton, 30.0, int(frames[-1]) + 1, frames.astype(np.int64), q, np.zeros((K, J, 3)))
    budgets = {"rotation": np.full(J, budget)}
    joints = {"rotation": list(range(J))}
    elem = {"rotation": 8}
    got = channel_keys(kclip, budgets, {"rotation": q}, {"rotation": q}, joints, elem)["rotation"]
    greedy = {"rotation": thin(frames, q, q, budgets["rotation"], True)}
    assert greedy["rotation"][:, 0].all()
    _share_key_sets(greedy, joints, elem)
    over = _track_error(frames, q, q, greedy["rotation"], True) > budget * (1 + 1e-9)
    greedy["rotation"][:, over] = True

    def cost(kept: np.ndarray) -> int:
        sets = {kept[:, j].tobytes(): int(kept[:, j].sum()) for j in range(J)}
        return sum(_TIME_ACCESSOR_JSON + 4 * n for n in sets.values()) + 8 * int(kept.sum())

    assert cost(got) < cost(greedy["rotation"])
    assert np.all(_track_error(frames, q, q, got, True) <= budget * (1 + 1e-9))


@needs_meshopt
def test_broken_meshopt_view_is_a_format_error(tmp_path: Path, sparse: KeyframedClip) -> None:
    from mocapcompress.errors import FormatError

    out = tmp_path / "b.gltf"
    conversion.write(out, sparse, meshopt=True, embed=True)
    doc = json.loads(out.read_text())
    ext = doc["bufferViews"][-1]["extensions"]["EXT_meshopt_compression"]
    ext["byteLength"] = 3  # truncated stream
    out.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=r"bufferViews\[\d+\]\.extensions\.EXT_meshopt_compression: cannot decode"):
        conversion.read(out)
    ext["byteLength"], ext["count"] = 1 << 20, ext["count"] + 1
    out.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match="EXT_meshopt_compression"):
        conversion.read(out)
