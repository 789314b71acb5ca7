"""Prometheus metrics, one registry per app (so several apps in one process never collide)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

from service.runtime.pool import PoolHooks, WorkerPool

LATENCY_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0)


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        self.requests = Counter(
            "s2h_http_requests", "HTTP requests", ["method", "route", "status"], registry=self.registry
        )
        self.latency = Histogram(
            "s2h_http_request_duration_seconds",
            "HTTP request latency (until the response is sent)",
            ["method", "route"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.frames = Counter("s2h_frames_retargeted", "frames retargeted", ["mode"], registry=self.registry)
        self.rigs_registered = Counter("s2h_rigs_registered", "rigs newly registered", registry=self.registry)
        self.task_latency = Histogram(
            "s2h_task_duration_seconds",
            "worker task latency, queueing included",
            ["task"],
            buckets=LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.overloaded = Counter(
            "s2h_overloaded", "requests refused with 503 (queue full)", registry=self.registry
        )
        self.queue_depth = Gauge("s2h_pool_queue_depth", "tasks waiting for a worker", registry=self.registry)
        self.busy = Gauge("s2h_pool_busy_workers", "workers running a task", registry=self.registry)
        self.workers = Gauge("s2h_pool_workers", "worker processes configured", registry=self.registry)
        self.restarts = Gauge(
            "s2h_pool_worker_restarts", "workers replaced after dying", registry=self.registry
        )

    def pool_hooks(self) -> PoolHooks:
        """What the pool pushes: task latency and refusals."""
        return PoolHooks(
            on_task_done=lambda task, seconds: self.task_latency.labels(task).observe(seconds),
            on_overload=self.overloaded.inc,
        )

    def bind_pool(self, pool: WorkerPool) -> None:
        """Gauges that read the pool live."""
        self.workers.set(pool.size)
        self.queue_depth.set_function(lambda: pool.queue_depth)
        self.busy.set_function(lambda: pool.busy)
        self.restarts.set_function(lambda: pool.restarts)
