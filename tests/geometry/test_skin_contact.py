"""Skin contacts: the 19 pairs from the 115 contact distances, and a report that sees a pinch open."""

from __future__ import annotations

import numpy as np
import pytest

from service.geometry.contact import CONTACT_PAIRS, N_CONTACT_PAIRS, pair_distances
from service.geometry.skin_contact import (
    N_SKIN_PAIRS,
    SKIN_CONTACT_THRESHOLD,
    SKIN_PAIRS,
    skin_contact_report,
    skin_distances,
)

from .hands import random_model, random_pose


def test_each_skin_pair_is_the_nearest_of_its_contact_pairs() -> None:
    """Built from the labels of the 115 pairs, not from the module's index arithmetic."""
    rng = np.random.default_rng(1)
    d = rng.uniform(0.0, 2.0, (7, N_CONTACT_PAIRS))
    skin = skin_distances(d)
    assert skin.shape == (7, N_SKIN_PAIRS) and N_SKIN_PAIRS == 19
    for k, pair in enumerate(SKIN_PAIRS):
        a, b = pair.split("-")
        if b == "palm":
            members = [i for i, lab in enumerate(CONTACT_PAIRS) if lab.startswith(f"tip:{a}-anchor:")]
        elif b.endswith(" phalanx"):
            finger = b.removesuffix(" phalanx")
            members = [
                i for i, lab in enumerate(CONTACT_PAIRS) if lab.startswith(f"tip:{a}-phalanx:{finger}")
            ]
        else:
            members = [CONTACT_PAIRS.index(f"tip:{a}-tip:{b}")]
        assert len(members) == {"palm": 9}.get(b, 3 if "phalanx" in b else 1)
        np.testing.assert_array_equal(skin[:, k], d[:, members].min(axis=1))


def test_a_pinch_that_opens_loses_recall() -> None:
    src = np.full((10, N_SKIN_PAIRS), 1.0)
    pinch = SKIN_PAIRS.index("index-thumb")
    src[:, pinch] = 0.13  # skin to skin
    closed = src.copy()
    closed[:, pinch] = 0.15
    opened = src.copy()
    opened[:, pinch] = 0.45
    half = src.copy()
    half[5:, pinch] = 0.45
    kept = skin_contact_report(src, closed)
    assert (kept.precision, kept.recall, kept.f1) == (1.0, 1.0, 1.0)
    (contact,) = kept.contacts
    assert contact.pair == "index-thumb" and contact.frames == 10 and contact.kept == 1.0
    assert contact.source == pytest.approx(0.13) and contact.result == pytest.approx(0.15)
    lost = skin_contact_report(src, opened)
    assert lost.recall == 0.0 and lost.precision == 1.0 and lost.f1 == 0.0
    assert lost.contacts[0].kept == 0.0 and lost.contacts[0].result == pytest.approx(0.45)
    assert skin_contact_report(src, half).recall == 0.5
    invented = skin_contact_report(opened, closed)
    assert invented.precision == 0.0 and invented.recall == 1.0 and invented.contacts == ()


def test_a_relaxed_hand_has_no_skin_contact() -> None:
    rng = np.random.default_rng(2)
    model = random_model(rng, "right")
    rest = pair_distances(model.fk(np.broadcast_to(np.eye(3), (1, 21, 3, 3)))[1])
    assert skin_distances(rest).min() > SKIN_CONTACT_THRESHOLD
    posed = pair_distances(model.fk(random_pose(rng, model, (20,)))[1])
    report = skin_contact_report(skin_distances(posed), skin_distances(posed))
    assert report.precision == report.recall == 1.0  # a motion keeps its own contacts
