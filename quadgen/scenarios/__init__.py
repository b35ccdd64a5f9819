"""The scenario files shipped with quadgen (``static.toml``, ``dynamic.toml``).

Load them with :func:`quadgen.scenario.load` (``load("static")``), which also reads your own
TOML files; the file format is documented there and in the comments of the shipped files.
"""
