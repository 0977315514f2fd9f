"""A viewer in the browser: one self-contained HTML page comparing a clip with its compression.

``mocapcompress view ORIGINAL [COMPRESSED] -O view.html`` writes it (see
``docs/viewer.md``). The compressed clip is played by three.js (``GLTFLoader``
and ``AnimationMixer``) on the exact ``.glb`` bytes the glTF writer produced,
next to the original's dense world joint positions; the page checks on load
that the three.js pose equals ``KeyframedClip.sample()`` at every key and writes
the result into ``<pre id="selftest">``.
"""

from __future__ import annotations

from mocapcompress.viewer.page import ViewerClip, build_page, prepare, prepare_clip, three_version, write_page

__all__ = ["ViewerClip", "build_page", "prepare", "prepare_clip", "three_version", "write_page"]
