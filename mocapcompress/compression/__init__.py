"""Key-frame compression: :mod:`.settings` in, :mod:`.pipeline` runs the stages, the methods select.

- :mod:`.settings`: :class:`~.settings.CompressionSettings`, every option checked once;
- :mod:`.pipeline`: :func:`~.pipeline.compress`, the ordered :data:`~.pipeline.STAGES`;
- :mod:`.stage`: what a stage receives (:class:`~.stage.Work`);
- stages: :mod:`.budget`, :mod:`.refine`, :mod:`.contacts`;
- key values: :mod:`.fit`, :mod:`.cubic`;
- :mod:`.methods`: the built-in compressors, each a plugin;
- :mod:`.stream`: bounded-latency selection over a stream of frames.
"""
