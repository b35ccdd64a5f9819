"""CasADi (SX) derivations of the quadgen kernels.

The math of the project lives here and only here.  ``python -m symbolic.generate``
turns the functions registered in :mod:`symbolic.registry` into C in ``generated/``.
"""
