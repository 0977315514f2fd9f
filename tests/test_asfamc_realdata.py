"""ASF/AMC reader on the CMU files in ../shared/data: every pair reads, and 01_01
agrees with the independent cgspeed BVH conversion of the same trial."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import conversion, kinematics
from mocapcompress.host.registry import get_registry
from mocapcompress.model import Clip, KeyframedClip

pytestmark = pytest.mark.realdata

ROOT_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"

# ASF bone -> (cgspeed BVH joint at the bone's start, BVH joint at its tip; None = that
# joint's end site). cgspeed collapses thorax (Spine1 -> Neck and the shoulders) and the
# wrists (LeftHand -> LeftFingerBase) to zero length, so those three bones are not compared.
BONES = {
    "lhipjoint": ("LHipJoint", "LeftUpLeg"), "lfemur": ("LeftUpLeg", "LeftLeg"),
    "ltibia": ("LeftLeg", "LeftFoot"), "lfoot": ("LeftFoot", "LeftToeBase"), "ltoes": ("LeftToeBase", None),
    "rhipjoint": ("RHipJoint", "RightUpLeg"), "rfemur": ("RightUpLeg", "RightLeg"),
    "rtibia": ("RightLeg", "RightFoot"), "rfoot": ("RightFoot", "RightToeBase"), "rtoes": ("RightToeBase", None),
    "lowerback": ("LowerBack", "Spine"), "upperback": ("Spine", "Spine1"),
    "lowerneck": ("Neck", "Neck1"), "upperneck": ("Neck1", "Head"), "head": ("Head", None),
    "lclavicle": ("LeftShoulder", "LeftArm"), "lhumerus": ("LeftArm", "LeftForeArm"),
    "lradius": ("LeftForeArm", "LeftHand"), "lhand": ("LeftFingerBase", "LFingers"),
    "lfingers": ("LFingers", None), "lthumb": ("LThumb", None),
    "rclavicle": ("RightShoulder", "RightArm"), "rhumerus": ("RightArm", "RightForeArm"),
    "rradius": ("RightForeArm", "RightHand"), "rhand": ("RightFingerBase", "RFingers"),
    "rfingers": ("RFingers", None), "rthumb": ("RThumb", None),
}
# Joints whose positions agree (the chains from the root through legs and spine are
# not collapsed): ASF joint (bone start, or the leaf's end site) -> BVH joint.
POSITIONS = {
    "root": "Hips", "lhipjoint": "LHipJoint", "lfemur": "LeftUpLeg", "ltibia": "LeftLeg",
    "lfoot": "LeftFoot", "ltoes": "LeftToeBase", "rhipjoint": "RHipJoint", "rfemur": "RightUpLeg",
    "rtibia": "RightLeg", "rfoot": "RightFoot", "rtoes": "RightToeBase",
    "lowerback": "LowerBack", "upperback": "Spine", "thorax": "Spine1",
}


def manifest_frames() -> dict[str, int]:
    with open(ROOT_DATA / "MANIFEST.tsv", newline="") as f:
        rows = csv.DictReader(f, delimiter="\t")
        return {r["local_path"]: int(r["frames"]) for r in rows if r["local_path"].endswith(".amc")}


AMCS = sorted(manifest_frames()) if ROOT_DATA.is_dir() else []
ASFS = sorted(p.name for p in (ROOT_DATA / "asfamc").glob("*.asf")) if ROOT_DATA.is_dir() else []


def _tip(sk, j: int) -> int:
    """The end site under joint ``j``."""
    ends = [c for c in sk.children(j) if sk.is_end[c]]
    assert len(ends) == 1, f"{sk.names[j]} has {len(ends)} end sites"
    return ends[0]


@pytest.mark.parametrize("rel", AMCS)
def test_every_motion_reads_with_its_subject_skeleton(rel: str, shared_data: Path) -> None:
    clip = mc.read(shared_data / rel)
    assert clip.num_frames == manifest_frames()[rel]
    assert int((~clip.skeleton.is_end).sum()) == 31 and int(clip.skeleton.is_end.sum()) == 7
    subject = Path(rel).name.split("_")[0]
    assert clip.metadata["asf:skeleton"] == f"{subject}.asf"
    assert clip.metadata["unit"] == pytest.approx(0.056444, rel=1e-4)  # the CMU FAQ's factor
    # Motion, not a frozen pose: the root travels and the knees bend.
    assert np.ptp(clip.translations[:, 0], axis=0).max() > 1.0
    knee = clip.skeleton.index("ltibia")
    assert mc.rotations.angle_between(clip.rotations[:, knee], mc.rotations.IDENTITY).max() > np.radians(10)


@pytest.mark.parametrize("name", ASFS)
def test_every_skeleton_reads_alone(name: str, shared_data: Path) -> None:
    clip = mc.read(shared_data / "asfamc" / name)
    assert clip.num_frames == 1 and clip.skeleton.num_joints == 38
    height = kinematics.body_height(clip)
    # Rest pose of a standing adult: 1.4 to 2.1 m from the lowest to the highest joint.
    assert 1.4 < height * clip.metadata["unit"] < 2.1


def test_vendored_copy_of_subject_01_is_the_same_skeleton(shared_data: Path) -> None:
    """01_fairmotion_copy.asf only adds a comment line (and is CRLF)."""
    amc = shared_data / "asfamc" / "01_01.amc"
    a = mc.read(amc)
    b = mc.read(amc, skeleton=str(shared_data / "asfamc" / "01_fairmotion_copy.asf"))
    assert a.skeleton.names == b.skeleton.names
    np.testing.assert_array_equal(a.skeleton.offsets, b.skeleton.offsets)
    np.testing.assert_array_equal(a.rotations, b.rotations)
    np.testing.assert_array_equal(a.translations, b.translations)


def _kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrix R minimising sum |R a_i - b_i|^2, for rows a, b of shape (N, 3)."""
    u, _, vt = np.linalg.svd(b.T @ a)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


@pytest.fixture(scope="module")
def pair() -> tuple[Clip, Clip]:
    amc = mc.read(ROOT_DATA / "asfamc" / "01_01.amc")
    bvh = mc.read(ROOT_DATA / "bvh" / "01_01.bvh")
    bvh = bvh.sample() if isinstance(bvh, KeyframedClip) else bvh
    return amc, bvh


def test_01_01_matches_the_cgspeed_bvh(pair: tuple[Clip, Clip]) -> None:
    amc, bvh = pair
    assert bvh.num_frames == amc.num_frames + 1  # cgspeed prepends a T-pose frame
    pa = kinematics.world_positions(amc)
    pb = kinematics.world_positions(bvh)[1:]
    ska, skb = amc.skeleton, bvh.skeleton

    def bone_a(name: str) -> np.ndarray:
        j = ska.index(name)
        kids = [c for c in ska.children(j)]
        return pa[:, kids[0]] - pa[:, j]  # every child of an ASF bone starts at its tip

    def bone_b(start: str, tip: str | None) -> np.ndarray:
        j = skb.index(start)
        t = _tip(skb, j) if tip is None else skb.index(tip)
        return pb[:, t] - pb[:, j]

    da = np.stack([bone_a(n) for n in BONES], axis=1)  # (F, B, 3)
    db = np.stack([bone_b(*BONES[n]) for n in BONES], axis=1)
    # One global rotation, estimated on the first frame's bone directions.
    unit = lambda v: v / np.linalg.norm(v, axis=-1, keepdims=True)  # noqa: E731
    r = _kabsch(unit(da[0]), unit(db[0]))
    da = da @ r.T
    cos = np.sum(unit(da) * unit(db), axis=-1)
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    f, b = np.unravel_index(int(np.argmax(angle)), angle.shape)
    assert angle.max() < 1.0, f"bone {list(BONES)[b]} is {angle.max():.3f} deg off at frame {f}"
    # The cgspeed conversion keeps the CMU axes: the estimated rotation is the identity.
    assert np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))) < 0.01

    height = kinematics.body_height(amc)
    pos_a = np.stack([pa[:, ska.index(n)] for n in POSITIONS], axis=1) @ r.T
    pos_b = np.stack([pb[:, skb.index(n)] for n in POSITIONS.values()], axis=1)
    err = np.linalg.norm(pos_a - pos_b, axis=-1)
    f, j = np.unravel_index(int(np.argmax(err)), err.shape)
    assert err.max() < 0.005 * height, (
        f"joint {list(POSITIONS)[j]} is {100 * err.max() / height:.3f}% of body height off at frame {f}"
    )
    # The end sites at the toes agree too (the leg chains are complete in both).
    for side in ("l", "r"):
        toe = "LeftToeBase" if side == "l" else "RightToeBase"
        e = np.linalg.norm(pa[:, _tip(ska, ska.index(side + "toes"))] @ r.T - pb[:, _tip(skb, skb.index(toe))], axis=-1)
        assert e.max() < 0.005 * height


def _world_metres(clip: Clip | KeyframedClip, default_unit: float) -> tuple[tuple[str, ...], np.ndarray]:
    """Joint names and world positions in metres; formats without units keep the source's."""
    dense = clip.sample() if isinstance(clip, KeyframedClip) else clip
    unit = dense.metadata.get("unit") or default_unit
    return dense.skeleton.names, kinematics.world_positions(dense) * unit


@pytest.mark.parametrize("suffix", [".bvh", ".glb", ".usda"])
def test_01_01_converts_through_the_pipeline(suffix: str, shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "asfamc" / "01_01.amc"
    dst = tmp_path / ("01_01" + suffix)
    # original poses at the keys, compared below, in every channel; measured, so the stats say how many
    exact = {"channel_tolerance": 0} if suffix in (".glb", ".gltf") else {}
    stats = conversion.convert(src, dst, fit=False, measure=True, write_options=exact).stats
    assert dst.is_file() and stats is not None
    assert 0 < stats.num_keys < stats.num_frames == 2751
    source = mc.read(src)
    names, want = _world_metres(source, source.metadata["unit"])
    back = mc.read(dst)
    back_names, got = _world_metres(back, source.metadata["unit"])
    assert (back.sample() if isinstance(back, KeyframedClip) else back).num_frames == 2751
    # Compare every joint the output kept by name, at the key frames (exact poses there).
    common = [n for n in names if n in back_names]
    assert len(common) >= 31
    keys = back.keys if isinstance(back, KeyframedClip) else np.arange(2751)
    ia = [names.index(n) for n in common]
    ib = [back_names.index(n) for n in common]
    err = np.linalg.norm(want[keys][:, ia] - got[keys][:, ib], axis=-1)
    assert err.max() < 1e-4, f"max {err.max():.3g} m"  # float32 in the files


def test_content_sniffing_finds_the_readers(shared_data: Path, tmp_path: Path) -> None:
    """Renamed files (no telling extension) resolve by content; the skeleton comes by option."""
    src = shared_data / "asfamc"
    motion = tmp_path / "take.txt"
    motion.write_bytes((src / "02_01.amc").read_bytes())
    skeleton = tmp_path / "skel.txt"
    skeleton.write_bytes((src / "01_fairmotion_copy.asf").read_bytes())  # CRLF, extra comment
    reg = get_registry()
    assert reg.reader_for(motion, None).item.name == "amc"
    assert reg.reader_for(skeleton, None).item.name == "asf"
    clip = mc.read(motion, skeleton=str(src / "02.asf"))
    assert clip.num_frames == 343


def test_mispaired_skeleton_reads_on_other_bone_lengths(shared_data: Path) -> None:
    """12.asf has subject 02's bone layout, so the mis-pairing is not a format error:
    the motion reads, on subject 12's bone lengths (documented limitation)."""
    amc = shared_data / "asfamc" / "02_01.amc"
    right = mc.read(amc)
    wrong = mc.read(amc, skeleton=str(shared_data / "asfamc" / "12.asf"))
    assert right.skeleton.names == wrong.skeleton.names
    np.testing.assert_allclose(right.rotations, wrong.rotations, atol=1e-6)  # same axes up to rounding
    assert np.abs(right.skeleton.offsets - wrong.skeleton.offsets).max() > 0.1
