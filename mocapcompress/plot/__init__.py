"""Pictures of what the compression did (the optional ``plot`` extra, matplotlib).

- :func:`plot_saliency`: one motion curve, its saliency, the mean threshold,
  the candidate clusters and the final keys;
- :func:`plot_error`: world joint error over time for several methods at one
  key budget;
- :func:`plot_poses`: a contact sheet of the key poses as stick figures;
- :func:`~mocapcompress.plot.report.write_report`: the saliency and error
  pictures of one conversion, as a PNG or a self-contained HTML page.

The numbers behind each picture come from :mod:`mocapcompress.plot.data`,
which needs no matplotlib. matplotlib is imported only when a picture is
drawn; without it the drawing functions raise
:class:`~mocapcompress.errors.MissingDependencyError`.
"""

from __future__ import annotations

from mocapcompress.plot.error import plot_error
from mocapcompress.plot.poses import plot_poses
from mocapcompress.plot.saliency import plot_saliency

__all__ = ["plot_saliency", "plot_error", "plot_poses"]
