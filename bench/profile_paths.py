"""cProfile of the in-process pipeline and of the worker's HTTP task at one clip length (default T = 3000).

``.venv/bin/python bench/profile_paths.py [--frames 3000] [--top 25] [--what pipeline|usecase|server]``

* ``pipeline``: ``service.retarget.retarget`` (asrn) on the suite's rigs and generated motion (hand pairs in
  sequence, ``PAIR_THREADS = 1``: cProfile only sees the calling thread);
* ``usecase``: ``tasks.retarget.retarget`` — what a worker runs for ``POST /v1/retarget`` (wire motion →
  ``Motion.parse``, record cache, pipeline, orjson body), JSON and GLB outputs;
* ``server``: the server process's share of a request: ``service.api.body.parse_fast`` (orjson, numpy
  checks, the envelope through pydantic) and the task payload pickled to the worker and back; then the same
  the pydantic way (``validate_json`` of the whole body, ``model_dump``, lists pickled), as before.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pickle
import pstats
import time

import orjson
import suite

from service.retarget import Motion, retarget, rig_from_record
from service.rigs.register import register_rig


def show(prof: cProfile.Profile, top: int, title: str) -> None:
    s = io.StringIO()
    stats = pstats.Stats(prof, stream=s).strip_dirs()
    stats.sort_stats("cumulative").print_stats(top)
    s.write("\n--- by own time ---\n")
    stats.sort_stats("tottime").print_stats(top)
    print(f"=== {title} ===")
    print(s.getvalue())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--what", choices=["pipeline", "usecase", "server", "all"], default="all")
    args = ap.parse_args()

    import service.retarget.pipeline as pipeline
    from service.inference import AsrnModel

    pipeline.PAIR_THREADS = 1  # cProfile sees the calling thread only: profile the pairs in sequence

    src_rec = register_rig(suite.SOURCE.read_bytes(), suite.SOURCE.name)
    dst_rec = register_rig(suite.TARGET.read_bytes(), suite.TARGET.name)
    source = rig_from_record(src_rec)
    model = AsrnModel(suite.MODEL)
    model.warmup()
    rotations = suite.generated_motion(source, args.frames)
    motion = Motion.parse(suite.FPS, rotations)

    if args.what in ("pipeline", "all"):
        retarget(src_rec, dst_rec, motion, mode="asrn", model=model)
        prof = cProfile.Profile()
        t0 = time.perf_counter()
        prof.enable()
        retarget(src_rec, dst_rec, motion, mode="asrn", model=model)
        prof.disable()
        show(prof, args.top, f"pipeline T={args.frames} ({time.perf_counter() - t0:.3f} s under cProfile)")

    wire = {"fps": suite.FPS, "rotations": {k: v.tolist() for k, v in rotations.items()}}
    if args.what in ("usecase", "all"):
        from service.tasks.retarget import RetargetTask, RigRef
        from service.tasks.retarget import retarget as retarget_task
        from service.tasks.state import WorkerState

        state = WorkerState(str(suite.MODEL), 1)  # what a worker holds: its own session and caches

        records = (src_rec.to_json(), dst_rec.to_json())
        for outputs in (("json",), ("glb",)):
            files = (None, suite.TARGET.read_bytes() if "glb" in outputs else None)
            request = RetargetTask(
                source=RigRef(("src", "e1"), suite.SOURCE.name),
                target=RigRef(("dst", "e1"), suite.TARGET.name),
                motion=wire,
                outputs=outputs,
                max_frames=10**6,
            )
            retarget_task(state, request, *records, *files)
            prof = cProfile.Profile()
            t0 = time.perf_counter()
            prof.enable()
            retarget_task(state, request, *records, *files)
            prof.disable()
            show(
                prof,
                args.top,
                f"tasks.retarget {outputs} T={args.frames} ({time.perf_counter() - t0:.3f} s)",
            )

    if args.what in ("server", "all"):
        from service.api.body import parse_fast
        from service.api.schemas import RetargetRequest

        body = orjson.dumps({"source_rig": "a", "target_rig": "b", "mode": "asrn", "motion": wire})
        prof = cProfile.Profile()
        t0 = time.perf_counter()
        prof.enable()
        parsed = parse_fast(body, "application/json")
        assert parsed is not None
        pickle.loads(pickle.dumps(parsed.request))
        prof.disable()
        show(prof, args.top, f"server share T={args.frames} ({time.perf_counter() - t0:.3f} s)")

        prof = cProfile.Profile()  # what the route did before service/api/body.py, for comparison
        t0 = time.perf_counter()
        prof.enable()
        req = RetargetRequest.model_validate_json(body)
        dumped = req.model_dump(mode="json", exclude_none=True)
        pickle.loads(pickle.dumps(dumped))
        prof.disable()
        title = f"server share before, pydantic body T={args.frames}"
        show(prof, args.top, f"{title} ({time.perf_counter() - t0:.3f} s)")


if __name__ == "__main__":
    main()
