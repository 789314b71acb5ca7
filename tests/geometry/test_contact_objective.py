"""The contact objective (service.geometry.contact_objective): its normal equations against finite
differences, and the semantic pass keeping a pinch closed when its contact terms are on."""

from __future__ import annotations

import numpy as np

from service.geometry.asm import asm_features
from service.geometry.contact import CONTACT_PAIRS, CONTACT_THRESHOLD, pair_distances
from service.geometry.contact_objective import ContactTerms
from service.geometry.kinematics import pose_from_angles
from service.geometry.metrics import PLAUSIBLE_LIMITS, limit_bounds
from service.geometry.refine import ContactRefinement, refine_contacts
from service.geometry.semantic import _unit, asm_vectors, optimise_asm, residuals
from tests.geometry.hands import random_model
from tests.geometry.test_refine import pinch_on

PINCH = CONTACT_PAIRS.index("tip:index-tip:thumb")  # the pair pinch_on closes
TIGHT = ContactRefinement(near=0.1, near_thumb=0.25, iterations=16)  # pulls only the pairs nearly touching
NEAR = TIGHT.pair_near()
BOUNDS = limit_bounds(PLAUSIBLE_LIMITS)


def test_normal_equations_are_gauss_newton_of_the_cost() -> None:
    rng = np.random.default_rng(0)
    source, model = random_model(rng), random_model(rng)
    pinch = pinch_on(source)[:2]
    d_src = pair_distances(pose_from_angles(source, pinch)[2], source.sigma)
    terms = ContactTerms(d_src, NEAR, weight=3.0)
    ang = pinch + rng.normal(0.0, 0.05, pinch.shape)
    Q, G, p = pose_from_angles(model, ang)
    JtJ, Jtr = terms.normal_equations(model, ang, Q, G, p)
    cost = terms.cost(model, p)
    assert np.all(cost > 0)
    eps = 1e-6
    grad = np.zeros((len(ang), 45))
    for q in range(45):
        bumped = ang.reshape(len(ang), 45).copy()
        bumped[:, q] += eps
        grad[:, q] = (terms.cost(model, pose_from_angles(model, bumped.reshape(ang.shape))[2]) - cost) / eps
    np.testing.assert_allclose(2.0 * Jtr[..., 0], grad, atol=1e-4 * np.abs(grad).max())  # ∇ w Σ r² = 2 w Jᵀr
    assert np.all(np.linalg.eigvalsh(JtJ) > -1e-9)  # JᵀJ: symmetric positive semi-definite
    np.testing.assert_allclose(JtJ, np.swapaxes(JtJ, 1, 2), rtol=1e-12, atol=1e-12 * np.abs(JtJ).max())


def test_the_semantic_pass_with_contact_terms_keeps_a_pinch_closed() -> None:
    rng = np.random.default_rng(3)
    source, target = random_model(rng), random_model(rng)
    pinch = pinch_on(source)
    _, G, p = pose_from_angles(source, pinch)
    src_asm, d_src = asm_features(G, p, source.M), pair_distances(p, source.sigma)
    start = refine_contacts(target, pinch, d_src, BOUNDS, TIGHT)  # closed on the target too

    def gap(ang: np.ndarray) -> np.ndarray:
        return pair_distances(pose_from_angles(target, ang)[2], target.sigma)[:, PINCH]

    assert np.all(gap(start) < CONTACT_THRESHOLD / 2)
    plain = optimise_asm(target, start, src_asm, BOUNDS, iterations=10)[0]
    terms = ContactTerms(d_src, NEAR, 1000.0)
    kept, kept_cost = optimise_asm(target, start, src_asm, BOUNDS, iterations=10, contacts=terms)
    assert np.all(gap(plain) > CONTACT_THRESHOLD)  # the directions alone open this pinch ...
    assert np.all(gap(kept) < CONTACT_THRESHOLD / 2)  # ... with the contact terms it stays closed
    r, _ = residuals(target, kept, _unit(asm_vectors(src_asm))[0])
    p_kept = pose_from_angles(target, kept)[2]
    np.testing.assert_allclose(kept_cost, np.sum(r**2, axis=(1, 2, 3)) + terms.cost(target, p_kept))
    low, high = BOUNDS
    assert np.all(kept >= low - 1e-12) and np.all(kept <= high + 1e-12)
