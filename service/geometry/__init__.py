"""Pure-numpy core of the method (docs/geometry.md): conventions, FK, TBS frames, ASM, metrics.

Conventions (declared once, in :mod:`service.geometry.conventions`): quaternions (x, y, z, w); rotation
matrices act on column vectors; right-handed; radians; seconds; float64 inside.

Modules: ``conventions`` (axis letters, ``TOL``, typed errors), ``quat`` (quaternions, matrices, 6D),
``skeleton`` (FK, §3), ``hand`` (hand order §1.1, ``HandModel``), ``tbs`` (§2), ``asm`` (§4, §5.1 layout),
``canonical`` (§10.2 frame, static input), ``mirror`` (§10.3), ``metrics`` (§6.3, §7), ``contact``
(contact measures), ``baselines`` (§7.3). This package imports numpy only.
"""
