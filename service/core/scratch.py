"""Temporary folders named after the process that makes them (``s2h-<pid>-<kind>-*`` in the temp dir).

Whoever ends a process can then remove what it left, even when the process was killed before its own
``TemporaryDirectory`` cleanup ran (the pool kills a worker past its timeout; docs/reliability.md). Nothing
is kept in the temp dir between tasks: a folder exists only while the work that needs it runs.
"""

from __future__ import annotations

import glob
import os
import shutil
import tempfile


def temporary_folder(kind: str) -> tempfile.TemporaryDirectory[str]:
    """A temporary folder of this process for ``kind`` of work (a context manager giving its path)."""
    return tempfile.TemporaryDirectory(prefix=f"s2h-{os.getpid()}-{kind}-")


def remove_temporary_folders_of(pid: int) -> None:
    """Remove every temporary folder process ``pid`` made (it has ended, or its work was abandoned)."""
    for path in glob.glob(os.path.join(tempfile.gettempdir(), f"s2h-{pid}-*")):
        shutil.rmtree(path, ignore_errors=True)
