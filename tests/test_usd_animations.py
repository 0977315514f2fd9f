"""USD writer: several animations as one SkelAnimation each; unit and up axis from the clip (issue 16)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mocapcompress import conversion, kinematics
from mocapcompress import rotations as rot
from mocapcompress.model import KeyframedClip
from mocapcompress.orientation import reorient
from mocapcompress.testing import make_clip

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdSkel  # noqa: E402


def _take(name: str | None, frames: int = 30, step: int = 3, **meta: object) -> KeyframedClip:
    clip = make_clip(frames=frames)
    keys = sorted({*range(0, frames, step), frames - 1})
    extra = {"animation": name} if name is not None else {}
    return clip.keyframed(keys, **extra, **meta)


_OPEN: list[Usd.Stage] = []  # stages stay open while their prims are used


def _anims(path: Path) -> list[Usd.Prim]:
    stage = Usd.Stage.Open(str(path))
    _OPEN.append(stage)
    return [p for p in stage.Traverse() if p.IsA(UsdSkel.Animation)]


def test_one_skel_animation_per_take_named_by_it_bound_to_the_first(tmp_path: Path) -> None:
    takes = [_take("Walk"), _take("walk cycle 2", step=5), _take("walk cycle 2", frames=12), _take(None)]
    out = tmp_path / "many.usda"
    conversion._write(out, takes[0], None, (), {}, tuple(takes[1:]))
    anims = _anims(out)
    assert [a.GetName() for a in anims] == ["Walk", "walk_cycle_2", "walk_cycle_2_1", "Animation_3"]
    stage = Usd.Stage.Open(str(out))
    skel = next(p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    assert UsdSkel.BindingAPI(skel).GetAnimationSourceRel().GetTargets() == [anims[0].GetPath()]
    for prim, take in zip(anims, takes, strict=True):
        samples = UsdSkel.Animation(prim).GetRotationsAttr().GetTimeSamples()
        assert samples == [float(k) for k in take.keys], prim.GetName()
    assert stage.GetEndTimeCode() == 29  # the longest take


def test_a_single_take_keeps_the_animation_prim_name(tmp_path: Path) -> None:
    out = tmp_path / "one.usda"
    conversion.write(out, _take("Walk"))
    assert [a.GetName() for a in _anims(out)] == ["Animation"]


def test_takes_at_other_rates_keep_their_seconds(tmp_path: Path) -> None:
    slow, fast = _take("slow"), _take("fast")
    fast = replace(fast, fps=fast.fps * 4)
    out = tmp_path / "rates.usda"
    conversion._write(out, slow, None, (), {}, (fast,))
    anims = _anims(out)
    codes = UsdSkel.Animation(anims[1]).GetRotationsAttr().GetTimeSamples()
    np.testing.assert_allclose(codes, fast.keys / 4)  # a key at frame k of the 4x-rate take: time code k / 4


def test_meters_per_unit_defaults_to_the_clip_unit(tmp_path: Path) -> None:
    for unit in (0.01, 1.0, 0.0254):
        out = tmp_path / f"u{unit}.usda"
        take = _take("a")
        conversion.write(out, replace(take, metadata={**take.metadata, "unit": unit}))
        assert UsdGeom.GetStageMetersPerUnit(Usd.Stage.Open(str(out))) == pytest.approx(unit)


def _root_translation(path: Path, time: float = 0.0) -> np.ndarray:
    prim = _anims(path)[0]
    return np.array(UsdSkel.Animation(prim).GetTranslationsAttr().Get(time))[0]


@pytest.mark.parametrize("key", ["up_axis", "usd:upAxis"])
def test_the_clip_up_axis_is_the_default(tmp_path: Path, key: str) -> None:
    take = _take("a")
    zup = replace(take, metadata={**take.metadata, key: "Z"})
    out = tmp_path / "z.usda"
    conversion.write(out, zup)
    assert UsdGeom.GetStageUpAxis(Usd.Stage.Open(str(out))) == "Z"
    np.testing.assert_allclose(_root_translation(out), zup.translations[0, 0], rtol=1e-6)  # not turned


def test_another_up_axis_converts_the_clip(tmp_path: Path) -> None:
    take = _take("a")
    zup = replace(take, metadata={**take.metadata, "up_axis": "Z"})
    out = tmp_path / "y.usda"
    conversion.write(out, zup, up_axis="Y")
    assert UsdGeom.GetStageUpAxis(Usd.Stage.Open(str(out))) == "Y"
    turned = reorient(zup, "Y")
    np.testing.assert_allclose(_root_translation(out), turned.translations[0, 0], rtol=1e-6, atol=1e-6)
    # The turn is a quarter turn about X: (x, y, z) -> (x, z, -y).
    t = zup.translations[0, 0]
    np.testing.assert_allclose(turned.translations[0, 0], [t[0], t[2], -t[1]], atol=1e-9)
    prim = _anims(out)[0]
    q = np.array([[*r.imaginary, r.real] for r in UsdSkel.Animation(prim).GetRotationsAttr().Get(0)])
    np.testing.assert_allclose(np.abs(np.sum(q[0] * turned.rotations[0, 0])), 1.0, atol=1e-6)
    assert not np.allclose(np.abs(np.sum(q[0] * rot.normalize(zup.rotations[0, 0]))), 1.0, atol=1e-3)


def test_a_bad_up_axis_option_is_one_line(tmp_path: Path) -> None:
    from mocapcompress.errors import OptionError

    with pytest.raises(OptionError, match="up_axis='X' must be Y or Z"):
        conversion.write(tmp_path / "x.usda", _take("a"), up_axis="X")


def test_takes_of_another_skeleton_are_refused(tmp_path: Path) -> None:
    from mocapcompress.errors import MocapError
    from mocapcompress.model import Skeleton

    other = _take("b")
    sk = other.skeleton
    renamed = Skeleton(tuple(f"x{n}" for n in sk.names), sk.parents, sk.offsets, sk.rest_rotations, sk.is_end)
    with pytest.raises(MocapError, match="another skeleton"):
        conversion._write(tmp_path / "bad.usda", _take("a"), None, (), {}, (replace(other, skeleton=renamed),))


@pytest.mark.realdata
def test_fox_gives_three_skel_animations_that_play_like_the_glb(shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "gltf" / "Fox.glb"
    out = tmp_path / "fox.usdc"
    result = conversion.convert(src, out)
    anims = _anims(out)
    assert [a.GetName() for a in anims] == ["Survey", "Walk", "Run"]
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0 and UsdGeom.GetStageUpAxis(stage) == "Y"
    # Each animation's time samples are its keys, in the first animation's time codes (Run is at 120 fps).
    fps = stage.GetTimeCodesPerSecond()
    assert not result.animations or all(stats is None for _, stats in result.animations)  # nothing measured
    for prim, w in zip(anims, result.written, strict=True):
        name = w.name
        take = conversion.read(src, animation=name)
        codes = UsdSkel.Animation(prim).GetRotationsAttr().GetTimeSamples()
        assert codes[-1] == pytest.approx((take.num_frames - 1) * fps / take.fps), name
        assert len(codes) == w.num_keys, name  # known without measuring
    first = conversion.read(src)
    assert isinstance(first, KeyframedClip) and kinematics.body_height(first.sample()) > 0
