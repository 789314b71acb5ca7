"""Admission across tenants (``service.runtime.admission``), on a clock the test moves."""

from __future__ import annotations

import threading

import pytest

from service.core.errors import Overloaded, QuotaExceeded
from service.runtime.admission import ACTIVE_S, Admission, RequestRate, TenantLimits


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def _fill(a: Admission[str], tenant: str, n: int) -> None:
    for k in range(n):
        a.submit(f"{tenant}{k}", tenant)


def test_a_tenant_alone_uses_the_whole_pool_then_gets_503() -> None:
    a: Admission[str] = Admission(2, 3, clock=Clock())
    _fill(a, "a", 5)
    with pytest.raises(Overloaded) as refused:
        a.submit("a5", "a")
    assert not isinstance(refused.value, QuotaExceeded) and refused.value.status == 503
    assert [a.take(), a.take()] == [("a0", "a", 0), ("a1", "a", 0)]  # both workers


def test_a_second_tenant_is_admitted_into_a_full_pool_and_the_first_gets_429() -> None:
    clock = Clock()
    a: Admission[str] = Admission(2, 3, clock=clock)
    _fill(a, "a", 5)
    a.submit("b0", "b")  # under its share (ceil(5 / 2) = 3) although the pool is full
    with pytest.raises(QuotaExceeded) as refused:
        a.submit("a5", "a")
    problem = refused.value
    assert problem.status == 429 and problem.slug == "quota-exceeded"
    assert problem.extensions == {"quota": "share", "limit": 3} and int(problem.headers["Retry-After"]) >= 1
    a.submit("b1", "b")
    a.submit("b2", "b")
    with pytest.raises(QuotaExceeded):
        a.submit("b3", "b")  # b at its share too


def test_waiting_tasks_are_served_one_tenant_after_the_other() -> None:
    a: Admission[str] = Admission(1, 10, clock=Clock())
    _fill(a, "a", 4)
    a.submit("b0", "b")
    a.submit("b1", "b")
    order = []
    for _ in range(6):
        taken = a.take()
        assert taken is not None
        order.append(taken[0])
        a.finish(taken[1], taken[2], 0.01)
    assert order == ["a0", "b0", "a1", "b1", "a2", "a3"]


def test_a_tenant_runs_its_share_of_the_workers_while_another_is_active() -> None:
    clock = Clock()
    a: Admission[str] = Admission(2, 8, clock=clock)
    _fill(a, "a", 4)
    first = a.take()
    assert first == ("a0", "a", 0)
    a.submit("b0", "b")
    b = a.take()
    assert b == ("b0", "b", 0)
    a.finish("b", 0, 0.01)  # b has nothing left, but asked just now: a still runs one at a time
    got: list[object] = []
    thread = threading.Thread(target=lambda: got.append(a.take()))
    thread.start()
    thread.join(0.2)
    assert thread.is_alive() and not got  # the second worker is kept for b's next request
    clock.now += ACTIVE_S + 0.01  # b went quiet: a may use both workers
    with a._cond:
        a._cond.notify_all()
    thread.join(5)
    assert got == [("a1", "a", 0)]


def test_an_express_worker_takes_only_express_tasks_in_tenant_turns() -> None:
    a: Admission[str] = Admission(1, 10, clock=Clock())
    _fill(a, "a", 3)  # long work
    a.submit("a-small", "a", cost=30, express=True)
    a.submit("b-small", "b", cost=30, express=True)
    assert a.take() == ("a0", "a", 0)  # the one worker: a long task
    # the express worker: b's small task (a just had its turn), then a's, outside a's share of one worker
    assert a.take(express_only=True) == ("b-small", "b", 30)
    assert a.take(express_only=True) == ("a-small", "a", 30)
    got: list[object] = []
    thread = threading.Thread(target=lambda: got.append(a.take(express_only=True)))
    thread.start()
    thread.join(0.2)
    assert thread.is_alive() and not got  # long tasks wait for the worker, never for the express one
    a.submit("b-small2", "b", cost=30, express=True)
    thread.join(5)
    assert got == [("b-small2", "b", 30)]
    for cost in (0, 30):  # a's long task and its small one are done: a's turn on the worker again
        a.finish("a", cost, 0.01)
    assert a.take() == ("a1", "a", 0)


def test_an_express_task_is_a_plain_task_for_the_other_workers() -> None:
    a: Admission[str] = Admission(1, 10, clock=Clock())
    a.submit("small", "a", cost=30, express=True)
    assert a.take() == ("small", "a", 30)


def test_fixed_per_tenant_caps() -> None:
    a: Admission[str] = Admission(4, 20, limits=TenantLimits(max_tasks=2, max_frames=100), clock=Clock())
    a.submit("a0", "a", cost=500)  # one task may be longer than the frame quota
    with pytest.raises(QuotaExceeded) as refused:
        a.submit("a1", "a", cost=1)
    assert refused.value.extensions == {"quota": "frames", "limit": 100}
    a.submit("b0", "b", cost=60)
    a.submit("b1", "b", cost=40)
    with pytest.raises(QuotaExceeded) as refused:
        a.submit("b2", "b")
    assert refused.value.extensions == {"quota": "tasks", "limit": 2}


def test_close_returns_what_waits() -> None:
    a: Admission[str] = Admission(1, 4, clock=Clock())
    _fill(a, "a", 3)
    assert a.take() == ("a0", "a", 0)
    assert sorted(a.close()) == ["a1", "a2"]
    assert a.take() is None


def test_requests_per_minute() -> None:
    clock = Clock()
    rate = RequestRate(3, clock=clock)
    for _ in range(3):
        rate.hit("a")
    with pytest.raises(QuotaExceeded) as refused:
        rate.hit("a")
    assert refused.value.extensions["quota"] == "requests-per-minute"
    assert refused.value.headers["Retry-After"] == "20"
    rate.hit("b")  # another tenant's bucket
    clock.now += 20
    rate.hit("a")
    RequestRate(0).hit("a")  # 0: no limit


def test_a_reservation_takes_a_place_before_the_task_exists() -> None:
    a: Admission[str] = Admission(1, 1, limits=TenantLimits(max_frames=100), clock=Clock())
    a.reserve("a")
    a.reserve("a")
    with pytest.raises(Overloaded):  # both places are taken: concurrent requests cannot all pass
        a.reserve("a")
    a.release("a")
    a.submit("a0", "a", cost=80, reserved=True)
    a.reserve("a")
    with pytest.raises(QuotaExceeded):  # the frame quota is checked when the reservation is filled
        a.submit("a1", "a", cost=80, reserved=True)
    assert a.tenant_outstanding("a") == 1  # the refused one's place was given back
    assert a.take() == ("a0", "a", 80)
