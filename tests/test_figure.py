"""The figure mesh geometry shared by the glTF and USD writers (mocapcompress.figure)."""

from __future__ import annotations

import numpy as np
import pytest

from mocapcompress.figure import BoneStyle, FigureMesh, bone_figure, octahedron, skeleton_extent


def _outward(mesh: FigureMesh) -> bool:
    """Every triangle of every 6-vertex piece faces away from the piece's centre (counter-clockwise outside)."""
    p = mesh.points
    for t in mesh.triangles:
        piece = p[6 * (t[0] // 6) : 6 * (t[0] // 6) + 6]
        normal = np.cross(p[t[1]] - p[t[0]], p[t[2]] - p[t[0]])
        if np.dot(normal, p[t].mean(axis=0) - piece.mean(axis=0)) <= 0:
            return False
    return True


@pytest.mark.parametrize(
    ("style", "layout"),
    [
        # a bone along +Z: the ring's first corner along Z x X = +Y, the second along Z x Y = -X
        (BoneStyle.SLIM, [[0, 0, 0], [0, 0, 1], [0, 0.08, 0.2], [-0.08, 0, 0.2], [0, -0.08, 0.2], [0.08, 0, 0.2]]),
        (BoneStyle.WIDE, [[0, 0, 0], [0, 0.1, 0.2], [-0.1, 0, 0.2], [0, -0.1, 0.2], [0.1, 0, 0.2], [0, 0, 1]]),
    ],
)
def test_one_bone_in_each_style(style: BoneStyle, layout: list[list[float]]) -> None:
    mesh = bone_figure(np.array([-1, 0]), np.array([[0.0, 0, 0], [0, 0, 1]]), style, min_length=1e-6)
    np.testing.assert_allclose(mesh.points, layout, atol=1e-15)
    assert mesh.joints.tolist() == [0] * 6
    assert mesh.triangles.shape == (8, 3) and _outward(mesh)


@pytest.mark.parametrize("style", list(BoneStyle))
def test_bones_follow_the_joints_and_face_outward(style: BoneStyle) -> None:
    rng = np.random.default_rng(3)
    parents = np.array([-1, 0, 1, 2, 1, 0, 5, -1, 7])
    positions = rng.normal(size=(9, 3))
    positions[8] = positions[7] + [0.0, 1e-9, 0]  # too short: no bone
    mesh = bone_figure(parents, positions, style, min_length=1e-6)
    # joints 1..6 have a bone, 7 is a second root, 8 is too close to its parent
    assert len(mesh) == 6 * 6 and mesh.triangles.shape == (8 * 6, 3)
    assert mesh.joints.tolist() == np.repeat([0, 1, 2, 1, 0, 5], 6).tolist()
    tips = (0, 1) if style is BoneStyle.SLIM else (0, 5)
    bones = mesh.points.reshape(6, 6, 3)
    np.testing.assert_array_equal(bones[:, tips[0]], positions[parents[1:7]])
    np.testing.assert_array_equal(bones[:, tips[1]], positions[1:7])
    assert mesh.triangles.max() == len(mesh) - 1 and _outward(mesh)


def test_no_bone_long_enough_is_an_empty_figure() -> None:
    mesh = bone_figure(np.array([-1, 0]), np.zeros((2, 3)), BoneStyle.WIDE, min_length=1e-6)
    assert len(mesh) == 0 and mesh.points.shape == (0, 3) and mesh.triangles.shape == (0, 3)
    single = bone_figure(np.array([-1]), np.zeros((1, 3)), BoneStyle.SLIM, min_length=1e-6)
    assert len(single) == 0


@pytest.mark.parametrize("style", list(BoneStyle))
def test_octahedron_marker(style: BoneStyle) -> None:
    mesh = octahedron(np.array([1.0, 2.0, 3.0]), 0.5, 4, style)
    np.testing.assert_allclose(np.linalg.norm(mesh.points - [1, 2, 3], axis=1), 0.5)
    assert mesh.joints.tolist() == [4] * 6 and _outward(mesh)


def test_skeleton_extent() -> None:
    assert skeleton_extent(np.array([[1.0, 2.0, 3.0]])) == 0.0
    assert skeleton_extent(np.array([[0.0, 0, 0], [1, -3, 2]])) == 3.0
