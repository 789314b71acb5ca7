"""Pure-numpy core of the method (docs/geometry.md): conventions, FK, TBS frames, ASM, metrics.

Conventions (declared once, in :mod:`service.geometry.conventions`): quaternions (x, y, z, w); rotation
matrices act on column vectors; right-handed; radians; seconds; float64 inside.
"""
