"""Up-axis guessing from the rest pose, the body's joints, and turning clips between up axes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_units import HEIGHT_CM, figure_clip, figure_skeleton  # tests/test_units.py

from mocapcompress import conversion, kinematics
from mocapcompress import rotations as rot
from mocapcompress.model import Clip, Skeleton
from mocapcompress.orientation import (
    body_root,
    guess_clip_up_axis,
    guess_up_axis,
    parse_up_axis,
    reference_joints,
    reorient,
    rest_figure,
    sample_frames,
)

#: Shared BVH files whose figure stands along Z in the world (checked by hand: head above feet along +Z).
Z_UP_BVH = {
    "blender_export_cmu_01-01_v01.bvh": "Blender export keeping Blender's Z-up axes; a floor 'root' above the pelvis",
    "pybvh_test1_mixed_orders.bvh": "Z-up offsets (spine along +Z)",
    "pybvh_test3_60joints.bvh": "Y-up offsets, stood along Z by a -80 degree root rotation in every frame",
}


def test_the_figure_is_y_up_and_turned_z_up() -> None:
    clip = figure_clip()
    assert guess_up_axis(clip.skeleton)[0] == "Y"
    assert guess_clip_up_axis(clip)[0] == "Y"
    z_up = reorient(clip, "Z")
    axis, how = guess_clip_up_axis(z_up)
    assert axis == "Z" and "up along Z" in how
    # reorient turns the root's rest rotation too, so the rest pose alone says Z as well.
    assert guess_up_axis(z_up.skeleton)[0] == "Z"


def test_any_heading_keeps_the_guess() -> None:
    clip = figure_clip()
    for degrees in (30.0, 45.0, 90.0, 135.0, 180.0):
        turn = rot.from_euler([[0, degrees, 0]], "XYZ")[0]
        r = np.array(clip.rotations)
        r[:, 0] = rot.multiply(turn, r[:, 0])
        assert guess_clip_up_axis(Clip(clip.skeleton, clip.fps, r, clip.translations))[0] == "Y", degrees
        assert guess_clip_up_axis(reorient(Clip(clip.skeleton, clip.fps, r, clip.translations), "Z"))[0] == "Z"


def test_root_rotation_undone_by_its_children_is_judged_as_seen() -> None:
    # Motion-from-video output: the hips turned 90 degrees, their children turned back; the figure stands on Y.
    clip = figure_clip()
    sk = clip.skeleton
    quarter = rot.from_euler([[90.0, 0, 0]], "XYZ")[0]
    r = np.array(clip.rotations)
    t = np.array(clip.translations)
    r[:, 0] = rot.multiply(quarter, r[:, 0])
    kids = np.nonzero(sk.parents == 0)[0]
    r[:, kids] = rot.multiply(rot.conjugate(quarter), r[:, kids])
    t[:, kids] = rot.rotate(rot.conjugate(quarter), t[:, kids])
    turned = Clip(sk, clip.fps, r, t)
    np.testing.assert_allclose(kinematics.world_positions(turned), kinematics.world_positions(clip), atol=1e-9)
    assert guess_clip_up_axis(turned)[0] == "Y"


def test_chains_and_unbranched_skeletons_stay_y() -> None:
    sk = Skeleton(("a", "b", "c"), np.array([-1, 0, 1]), np.array([[0, 0, 0], [0, 0, 2.0], [0, 0, 3.0]]))
    axis, how = guess_up_axis(sk)
    assert axis == "Y" and "do not branch like a figure" in how and isinstance(rest_figure(sk), str)


def test_a_skeleton_without_a_mirror_plane_is_no_figure() -> None:
    sk = figure_skeleton()
    offsets = np.array(sk.offsets)
    offsets[sk.names.index("LeftForeArm")] = [0.0, 0.0, 28.0]  # one arm points forward, the other sideways
    offsets[sk.names.index("LeftLeg")] = [20.0, -20.0, 15.0]
    odd = Skeleton(sk.names, sk.parents, offsets, is_end=sk.is_end)
    why = rest_figure(odd)
    assert isinstance(why, str) and "no left-right mirror plane" in why
    assert guess_up_axis(odd) == ("Y", f"guessed: {why}, so Y (the convention)")


def test_reference_joints_and_body_root() -> None:
    plain = figure_skeleton()
    assert not reference_joints(plain).any() and body_root(plain) == 0
    ref = figure_skeleton(reference=(380.0, 95.0, 0.0))
    assert reference_joints(ref).tolist()[:2] == [True, False] and body_root(ref) == 1
    # A 4-joint chain is not a figure under a reference node.
    chain = Skeleton(("r", "a", "b", "c"), np.array([-1, 0, 1, 2]), np.zeros((4, 3)) + [0, 1, 0])
    assert not reference_joints(chain).any()


def test_a_far_reference_root_does_not_sway_the_guess() -> None:
    clip = figure_clip(reference=(380.0, 95.0, 0.0))
    assert guess_clip_up_axis(clip)[0] == "Y"
    assert guess_clip_up_axis(reorient(clip, "Z"))[0] == "Z"


def test_sample_frames() -> None:
    assert sample_frames(1).tolist() == [0]
    assert sample_frames(5).tolist() == [0, 1, 2, 3, 4]
    idx = sample_frames(100_000, 32)
    assert len(idx) == 32 and idx[0] == 0 and idx[-1] == 99_999 and np.all(np.diff(idx) > 0)


def test_parse_up_axis() -> None:
    assert parse_up_axis(" z ", "o") == "Z" and parse_up_axis("Y", "o") == "Y"
    with pytest.raises(ValueError, match=r"^reader 'bvh': option up='X' must be Y or Z$"):
        parse_up_axis("X", "reader 'bvh': option up")


def test_reorient_keeps_the_height_and_swaps_the_axis() -> None:
    clip = figure_clip()
    z_up = reorient(clip, "Z")
    p = kinematics.world_positions(z_up)
    assert np.ptp(p[0, :, 2]) == pytest.approx(HEIGHT_CM)
    back = reorient(z_up, "Y")
    np.testing.assert_allclose(kinematics.world_positions(back), kinematics.world_positions(clip), atol=1e-9)


def _shared_figures(shared: Path) -> list[Path]:
    return sorted(shared.glob("bvh/*.bvh")) + sorted(shared.glob("asfamc/*.amc")) + sorted(shared.glob("asfamc/*.asf"))


@pytest.mark.realdata
def test_every_shared_bvh_and_asf_gets_its_up_axis(shared_data: Path) -> None:
    files = _shared_figures(shared_data)
    assert len(files) > 60
    checked = 0
    for path in files:
        clip = conversion.read(path)
        want = "Z" if path.name in Z_UP_BVH else "Y"
        assert clip.metadata["up_axis"] == want, (path.name, clip.metadata["up_axis:how"])
        assert clip.metadata["up_axis:source"] == "guess"
        # The guess agrees with the world, by the joints' names: the middle frame's head sits above its feet.
        names = [n.lower() for n in clip.skeleton.names]
        head = [j for j, n in enumerate(names) if "head" in n]
        feet = [j for j, n in enumerate(names) if any(k in n for k in ("foot", "toe", "ankle"))]
        if head and feet:
            mid = clip.num_frames // 2
            p = kinematics.pose_positions(clip.skeleton, clip.rotations[[mid]], clip.translations[[mid]])[0]
            d = p[head[0]] - p[feet].mean(axis=0)
            other = "Y" if want == "Z" else "Z"
            assert abs(d["XYZ".index(want)]) > abs(d["XYZ".index(other)]), path.name
            checked += 1
    assert checked > 55


@pytest.mark.realdata
def test_every_shared_figure_turned_to_the_other_axis_is_guessed_so(shared_data: Path) -> None:
    for path in _shared_figures(shared_data):
        clip = conversion.read(path)
        if isinstance(rest_figure(clip.skeleton), str):
            continue  # chains: Y whatever they do (the convention)
        other = "Y" if clip.metadata["up_axis"] == "Z" else "Z"
        assert guess_clip_up_axis(reorient(clip, other))[0] == other, path.name


def test_a_rest_pose_facing_off_the_axes_finds_its_mirror_plane() -> None:
    # The rest pose turned 40 degrees about Y (a root rest rotation): no axis plane mirrors it, a tilted one does.
    sk = figure_skeleton()
    rest = np.array(sk.rest_rotations)
    rest[0] = rot.from_euler([[0, 40.0, 0]], "XYZ")[0]
    turned = Skeleton(sk.names, sk.parents, sk.offsets, rest, sk.is_end)
    fig = rest_figure(turned)
    assert not isinstance(fig, str)
    assert abs(fig.lateral @ rot.rotate(rest[0], [1.0, 0, 0])) > 0.99  # the turned X axis is its left-right
    assert fig.height == pytest.approx(HEIGHT_CM)
    assert guess_up_axis(turned)[0] == "Y"
    z_rest = np.array(rest)
    z_rest[0] = rot.multiply(rot.from_euler([[90.0, 0, 0]], "XYZ")[0], rest[0])
    assert guess_up_axis(Skeleton(sk.names, sk.parents, sk.offsets, z_rest, sk.is_end))[0] == "Z"
