"""glTF fixtures: a hand-shaped two-joint file, one defect per file in fixtures/bad/ with its golden message.

The fixtures are small enough to build here; ``test_fixtures_are_current`` checks
that the committed files are exactly what :func:`_fixtures` builds (regenerate
with ``python tests/test_gltf_bad.py``).
"""

from __future__ import annotations

import base64
import copy
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from mocapcompress import conversion, kinematics
from mocapcompress import rotations as rot
from mocapcompress.errors import FormatError, UnsupportedFeatureError

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


def _fixtures() -> dict[str, bytes]:
    """Every glTF fixture by its path under fixtures/."""
    times = np.array([0.0, 1.0], np.float32)
    s = np.sqrt(0.5)
    rots = np.array([[0, 0, 0, 1], [0, 0, s, s]], np.float32)  # identity -> 90 degrees about z
    blob = times.tobytes() + rots.tobytes()
    uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    good = {
        "asset": {"version": "2.0", "generator": "mocapcompress test fixture (hand-shaped)"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {"name": "hip", "children": [1], "translation": [0.0, 1.0, 0.0]},
            {"name": "knee", "translation": [0.0, -0.5, 0.0]},
        ],
        "skins": [{"name": "legs", "joints": [0, 1]}],
        "animations": [{"name": "bend",
                        "samplers": [{"input": 0, "output": 1, "interpolation": "LINEAR"}],
                        "channels": [{"sampler": 0, "target": {"node": 1, "path": "rotation"}}]}],
        "buffers": [{"byteLength": len(blob), "uri": uri}],
        "bufferViews": [{"buffer": 0, "byteLength": len(blob)}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0.0], "max": [1.0]},
            {"bufferView": 0, "byteOffset": 8, "componentType": 5126, "count": 2, "type": "VEC4"},
        ],
    }
    out: dict[str, bytes] = {}

    def put(name: str, doc: dict) -> None:
        out[name] = (json.dumps(doc, indent=1) + "\n").encode()

    def variant(name: str, change) -> None:
        doc = copy.deepcopy(good)
        change(doc)
        put(name, doc)

    put("gltf_two_joints.gltf", good)
    variant("bad/gltf_no_skin.gltf", lambda d: d.pop("skins"))
    variant("bad/gltf_no_animation.gltf", lambda d: d.pop("animations"))
    variant("bad/gltf_matrix_animated.gltf", lambda d: d["nodes"].__setitem__(
        1, {"name": "knee", "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, -0.5, 0, 1]}))
    variant("bad/gltf_missing_bin.gltf", lambda d: d["buffers"][0].update(uri="gltf_missing_bin.bin"))
    variant("bad/gltf_bad_base64.gltf", lambda d: d["buffers"][0].update(uri=uri[:-8] + "*%$#@!=="))
    variant("bad/gltf_short_buffer.gltf", lambda d: (d["buffers"][0].update(byteLength=80),
                                                     d["bufferViews"][0].update(byteLength=80)))
    decreasing = np.array([1.0, 0.5], np.float32).tobytes() + rots.tobytes()
    variant("bad/gltf_times_decreasing.gltf", lambda d: d["buffers"][0].update(
        uri="data:application/octet-stream;base64," + base64.b64encode(decreasing).decode()))
    out["bad/gltf_syntax.gltf"] = (json.dumps(good, indent=1).replace('"skins": [', '"skins": [,', 1) + "\n").encode()
    # A GLB whose header claims more bytes than the file has.
    j = json.dumps({**good, "buffers": [{"byteLength": len(blob)}]}).encode()
    j += b" " * (-len(j) % 4)
    glb = (b"glTF" + struct.pack("<II", 2, 12 + 8 + len(j) + 8 + len(blob)) + struct.pack("<I", len(j)) + b"JSON"
           + j + struct.pack("<I", len(blob)) + b"BIN\0" + blob)
    out["bad/gltf_truncated.glb"] = glb[:-20]
    return out


def test_fixtures_are_current() -> None:
    for name, data in _fixtures().items():
        assert (FIXTURES / name).read_bytes() == data, f"fixtures/{name} is stale: run python {__file__}"


def test_two_joint_fixture() -> None:
    pytest.importorskip("pygltflib")
    clip = conversion.read(FIXTURES / "gltf_two_joints.gltf", sparse=False, fps=4)
    assert clip.skeleton.names == ("hip", "knee") and list(clip.skeleton.parents) == [-1, 0]
    assert clip.num_frames == 5 and clip.metadata["gltf:animation"] == "bend"
    angles = np.degrees(rot.angle_between(clip.rotations[:, 1], rot.IDENTITY))
    np.testing.assert_allclose(angles, [0, 22.5, 45, 67.5, 90], atol=1e-4)  # slerp: uniform angle steps
    # The knee hangs 0.5 below the hip, which sits 1 up: world positions in metres.
    np.testing.assert_allclose(kinematics.world_positions(clip)[0], [[0, 1, 0], [0, 0.5, 0]], atol=1e-7)
    assert clip.skeleton.is_end.tolist() == [False, False]  # the knee is animated: a joint, not an end site


GOLDEN = [
    ("gltf_no_skin.gltf", UnsupportedFeatureError,
     "no skin: this file has no skins; the glTF reader reads skinned animations"),
    ("gltf_no_animation.gltf", UnsupportedFeatureError,
     "no animation: this file has no animations; the glTF reader reads skinned animations"),
    ("gltf_matrix_animated.gltf", FormatError,
     "animations[0].channels[0] animates the rotation of nodes[1] ('knee'), which has a 'matrix'; "
     "glTF only animates nodes given by translation/rotation/scale"),
    ("gltf_missing_bin.gltf", FormatError, "buffers[0]: cannot read 'gltf_missing_bin.bin' (No such file or directory)"),
    ("gltf_bad_base64.gltf", FormatError, "buffers[0]: broken base64 data URI"),
    ("gltf_short_buffer.gltf", FormatError, "buffers[0] is truncated: byteLength 80, but 40 bytes are there"),
    ("gltf_times_decreasing.gltf", FormatError,
     "animations[0].channels[0]: key times must be finite and strictly increasing"),
    ("gltf_syntax.gltf", FormatError, "35:12: glTF JSON: invalid JSON: Expecting value"),
    ("gltf_truncated.glb", FormatError, "GLB file truncated: the header says 832 bytes, the file has 812"),
]


@pytest.mark.parametrize("name, kind, message", GOLDEN)
def test_golden_messages(name: str, kind: type, message: str) -> None:
    pytest.importorskip("pygltflib")
    path = FIXTURES / "bad" / name
    with pytest.raises(kind) as info:
        conversion.read(path)
    assert type(info.value) is kind
    text = str(info.value)
    assert text.startswith(f"{path}:") and message in text, text


if __name__ == "__main__":
    for rel, content in _fixtures().items():
        (FIXTURES / rel).write_bytes(content)
