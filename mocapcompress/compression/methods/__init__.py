"""The built-in key-frame selectors, one module each.

Each module implements the ``mocap_compressors`` hook and is registered through an
entry point in this project's ``pyproject.toml``, exactly like a third-party
compressor: adding one is a module here and one entry-point line.
"""
