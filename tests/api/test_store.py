"""What only the SQLite store does: its secret lives in the data directory (kept across reopen, another per
directory), and a read-only directory is a clear 503. The behaviour both stores share is the contract suite,
tests/scaling/test_store_contract.py, which runs on SQLite too."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from service.core.errors import StoreUnavailable
from service.rigs.register import register_rig
from service.store import SQLiteStore
from tests.conftest import FIXTURES


def _put(store: SQLiteStore, tenant: str, content: bytes, name: str = "hand") -> tuple[str, bool]:
    rig_id = store.rig_id(tenant, content)
    row, created = store.put_rig(
        tenant,
        rig_id,
        name=name,
        format="glb",
        content=content,
        filename="hand.glb",
        media_type="model/gltf-binary",
        record={"version": 1, "hands": {}},
    )
    assert row.id == rig_id
    return rig_id, created


def test_secret_survives_reopen_and_differs_between_stores(tmp_path: Path) -> None:
    first = SQLiteStore(tmp_path / "one")
    rig_id, _ = _put(first, "a", b"bytes")
    first.close()
    again = SQLiteStore(tmp_path / "one")
    assert again.rig_id("a", b"bytes") == rig_id
    assert again.get_rig("a", rig_id) is not None
    assert again.integrity_check()
    assert SQLiteStore(tmp_path / "two").rig_id("a", b"bytes") != rig_id


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_read_only_data_dir_is_a_clear_503(tmp_path: Path) -> None:
    store = SQLiteStore(tmp_path)
    _put(store, "a", b"x")
    store.close()
    db = tmp_path / "s2h.sqlite3"
    for path in [db, *tmp_path.glob("s2h.sqlite3-*")]:
        path.chmod(stat.S_IRUSR)
    tmp_path.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        with pytest.raises(StoreUnavailable) as err:
            ro = SQLiteStore(tmp_path)
            _put(ro, "a", b"y")
        assert str(tmp_path) not in err.value.detail
    finally:
        tmp_path.chmod(stat.S_IRWXU)
        for path in tmp_path.iterdir():
            path.chmod(stat.S_IRUSR | stat.S_IWUSR)


def test_a_rig_registered_on_two_machines_has_one_etag(tmp_path: Path) -> None:
    """Registration is deterministic but for ``timings_ms`` (the machine's speed): two stores (two machines,
    the second 40 times slower) give the same upload the same ETag and keep each its own timings."""
    data = (FIXTURES / "rigs" / "godot-xr-hand" / "hand_l.gltf").read_bytes()
    records = [register_rig(data, "hand_l.gltf").to_json() for _ in range(2)]
    records[1]["timings_ms"] = {stage: 40 * ms + 1 for stage, ms in records[1]["timings_ms"].items()}
    assert {k: v for k, v in records[0].items() if k != "timings_ms"} == {
        k: v for k, v in records[1].items() if k != "timings_ms"
    }
    rows = []
    for machine, record in zip(("one", "two"), records, strict=True):
        store = SQLiteStore(tmp_path / machine)
        row, created = store.put_rig(
            "a",
            store.rig_id("a", data),
            name="hand_l",
            format="gltf",
            content=data,
            filename="hand_l.gltf",
            media_type="model/gltf+json",
            record=record,
        )
        assert created and row.record["timings_ms"] == record["timings_ms"]
        rows.append(row)
        store.close()
    assert rows[0].id != rows[1].id and rows[0].etag == rows[1].etag
