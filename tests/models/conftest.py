"""tests/models: idle OpenMP threads must sleep, not spin, on the shared 2-core machine (see models/train.py).

Set before any test module imports torch (OpenMP reads it once, at load).
"""

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
