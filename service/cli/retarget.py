"""``s2h retarget SOURCE_RIG TARGET_RIG (--motion CLIP.json [--pose NAME] | --animation NAME) -o OUT``, or
``s2h retarget TARGET_RIG --landmarks FILE [--pose NAME] [--side SIDE] -o OUT`` (tracked joint positions).

Offline by default: the two files are registered in process and the clip retargeted with the same code the
service's workers run (:mod:`service.tasks`), the ASRN from ``models/asrn.onnx`` (or ``S2H_MODEL``).
With ``--server URL`` the same request goes to a running service over HTTP (``POST /v1/rigs`` for both files,
then ``POST /v1/retarget``; a clip over the server's synchronous limit goes through ``/v1/jobs``).

Exit codes: 0 done, 1 bad input (the problem's detail is printed), 2 usage, 3 server, network or model
unavailable.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import logging
import os
import struct
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

EXIT_OK, EXIT_INPUT, EXIT_USAGE, EXIT_SERVER = 0, 1, 2, 3
MODES = ("asrn", "tbs_copy", "copy", "direction_copy")
SIDES = ("left", "right")


class CliError(Exception):
    """A failure to report as ``s2h: <message>`` with an exit code (1 input, 3 server/network)."""

    def __init__(self, message: str, code: int = EXIT_INPUT) -> None:
        super().__init__(message)
        self.code = code


# -- arguments ---------------------------------------------------------------------------------------------
def add_parser(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "retarget",
        help="retarget a clip from one rig onto another (offline, or on a server with --server)",
        description="Retarget the finger motion of SOURCE_RIG onto TARGET_RIG, or of tracked landmarks "
        "(--landmarks, then only TARGET_RIG). Offline (in process) by default; --server sends the same "
        "request to a running s2h service.",
        epilog="exit codes: 0 ok, 1 bad input, 2 usage, 3 server/network/model unavailable",
    )
    p.add_argument(
        "source",
        metavar="SOURCE_RIG",
        help="rig the motion was made for (GLB, glTF, VRM, FBX); with --landmarks, the target rig",
    )
    p.add_argument("target", metavar="TARGET_RIG", nargs="?", help="rig to retarget onto")
    motion = p.add_mutually_exclusive_group(required=True)
    motion.add_argument(
        "--motion",
        metavar="CLIP.json",
        help='a motion file: {"fps": 30, "rotations": {"<source node>": [[x, y, z, w], ...]}}',
    )
    motion.add_argument(
        "--animation", metavar="NAME", help="an animation stored in the source file (name, or index)"
    )
    motion.add_argument(
        "--landmarks",
        metavar="FILE",
        help='tracked joint positions instead of a source rig: {"layout": "mediapipe-21" | "webxr-25", '
        '"side", "fps", "positions": [[[x, y, z], ...] | null, ...]}, or WebXR joint poses (4x4 matrices, '
        "as the iwer fixture) with --pose",
    )
    p.add_argument(
        "--pose",
        metavar="[SIDE/]NAME",
        help="with --motion naming a pose file (the godot-xr fixture poses.json): retarget that one pose; "
        "with --landmarks naming a WebXR joint-pose file: that pose",
    )
    p.add_argument(
        "--side",
        choices=SIDES,
        help="with --landmarks: the hand's anatomical side (required for a joint-pose file; overrides the "
        "file's)",
    )
    p.add_argument(
        "--no-smoothing",
        dest="smoothing",
        action="store_false",
        help="with --landmarks: send the positions as they are (default: tracking jitter is filtered out)",
    )
    p.add_argument(
        "-o", "--output", required=True, metavar="OUT", help="out.glb (target rig animated) or out.json"
    )
    p.add_argument("--format", choices=("glb", "json"), help="output format (default: from OUT's suffix)")
    p.add_argument("--mode", choices=MODES, default="asrn", help="default: asrn (the network)")
    p.add_argument(
        "--frame-policy",
        choices=("native", "resample"),
        default=None,
        help="mode asrn: run the network on the clip's frames (native, the default) or resample to its "
        "5 fps training rate and slerp back",
    )
    p.add_argument(
        "--no-clamp",
        dest="anatomical_clamp",
        action="store_false",
        help="mode asrn: let the solves go as far as the start's own angles (default: clamp to the "
        "anatomical limits, widened to wherever the source goes)",
    )
    p.add_argument(
        "--no-contacts",
        dest="keep_contacts",
        action="store_false",
        help="mode asrn: skip the contact refinement (default: pinches and rings stay closed)",
    )
    p.add_argument(
        "--fast",
        dest="semantic_refinement",
        action="store_false",
        help="mode asrn: skip the choice of start and the semantic pass (default: the better of the "
        "network, TBS Copy and direction copy per key frame, refined towards the source's semantic matrix)",
    )
    p.add_argument(
        "--target-animation",
        metavar="NAME",
        help="fix the fingers of this animation stored in TARGET_RIG (name, or index): the output is that "
        "animation with the retargeted fingers at its key times, every other channel kept",
    )
    p.add_argument(
        "--hands",
        metavar="SRC:DST",
        action="append",
        help="map a source hand onto a target hand, e.g. left:right (repeat or comma-separate)",
    )
    p.add_argument("--server", metavar="URL", help="run on this s2h service instead of in process")
    p.add_argument(
        "--api-key", metavar="KEY", default=None, help="bearer key for --server (default: $S2H_API_KEY)"
    )
    p.add_argument(
        "--timeout", type=float, default=600.0, help="seconds to wait for the server (default 600)"
    )
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    return p


def _hands(values: list[str] | None, parser_error: Any) -> dict[str, str] | None:
    if not values:
        return None
    out: dict[str, str] = {}
    for item in (v.strip() for value in values for v in value.split(",")):
        if not item:
            continue
        src, sep, dst = item.partition(":")
        if not sep or src not in SIDES or dst not in SIDES:
            parser_error(f"--hands: expected SRC:DST with sides left/right, got {item!r}")
        out[src] = dst
    return out


def _output_format(args: argparse.Namespace, parser_error: Any) -> str:
    if args.format:
        return str(args.format)
    suffix = Path(args.output).suffix.lower()
    if suffix in (".glb", ".json"):
        return suffix[1:]
    parser_error(f"-o {args.output}: name it .glb or .json, or pass --format")
    raise AssertionError  # pragma: no cover - parser_error exits


def _selector(text: str | None) -> str | int | None:
    """An animation named on the command line: an index when it is all digits, else a name."""
    return None if text is None else int(text) if text.isdigit() else text


def _motion(args: argparse.Namespace) -> dict[str, Any]:
    if args.animation is not None:
        return {"animation": _selector(args.animation)}
    path = Path(args.motion)
    raw = _read_json(path, "--motion")
    if isinstance(raw, dict) and isinstance(raw.get("motion"), dict):
        raw = raw["motion"]  # a whole retarget request body is fine too
    if isinstance(raw, dict) and isinstance(raw.get("poses"), dict):
        raw = _pose(raw["poses"], args.pose, path)
    elif args.pose:
        raise CliError(f"--pose: {path} is not a pose file (no 'poses')")
    from pydantic import TypeAdapter, ValidationError

    from service.api.schemas import Motion

    try:
        motion = TypeAdapter(Motion).validate_python(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ()) if p not in ("tracks", "animation"))
        raise CliError(f"--motion {path}: {where + ': ' if where else ''}{first['msg']}") from None
    dumped: dict[str, Any] = motion.model_dump(mode="json")
    return dumped


def _pose(poses: dict[str, Any], wanted: str | None, path: Path) -> dict[str, Any]:
    """One pose of a pose file (``{"poses": {side: {name: {node: [x, y, z, w]}}}}``, as the godot-xr fixture
    poses) as a one-frame motion. ``wanted`` is ``NAME`` or ``SIDE/NAME``."""
    if _joint_matrices(poses):
        raise CliError(
            f"--motion {path} holds WebXR joint poses (4x4 joint matrices, as the iwer fixture), not node "
            "rotations: retarget them as tracked landmarks with --landmarks {path} --pose NAME --side SIDE "
            "TARGET_RIG, or give --motion node-local quaternions [x, y, z, w] per node, as in "
            "fixtures/motions/godot-xr-hand-poses/poses.json ({side: {name: {node: [x, y, z, w]}}})"
        )
    names = [f"{side}/{name}" for side, group in poses.items() if isinstance(group, dict) for name in group]
    if not wanted:
        raise CliError(f"--motion {path} holds poses: pick one with --pose ({', '.join(names[:12])}, ...)")
    side, _, name = wanted.rpartition("/")
    for candidate in [side] if side else list(poses):
        group = poses.get(candidate)
        if isinstance(group, dict) and isinstance(group.get(name), dict):
            return {"fps": 30, "rotations": {node: [q] for node, q in group[name].items()}}
    raise CliError(f"--pose {wanted}: not in {path} (it has {', '.join(names[:12])}, ...)")


def _joint_matrices(poses: dict[str, Any]) -> bool:
    """A pose file of joint matrices (``{name: {joint: {"matrix": [16 numbers], ...}}}``, WebXR style)."""
    for group in poses.values():
        if isinstance(group, dict):
            for joint in group.values():
                if isinstance(joint, dict) and "matrix" in joint:
                    return True
    return False


#: the 25 XRHand joints in their order (the ``webxr-25`` layout)
WEBXR_JOINTS = (
    "wrist",
    *(f"thumb-{j}" for j in ("metacarpal", "phalanx-proximal", "phalanx-distal", "tip")),
    *(
        f"{f}-finger-{j}"
        for f in ("index", "middle", "ring", "pinky")
        for j in ("metacarpal", "phalanx-proximal", "phalanx-intermediate", "phalanx-distal", "tip")
    ),
)


def _landmarks(args: argparse.Namespace) -> dict[str, Any]:
    """The ``source_landmarks`` member from ``--landmarks FILE``: the object itself (or a request body that
    holds one), or one pose of a WebXR joint-pose file (``--pose``; the translations of its 4x4 matrices)."""
    path = Path(args.landmarks)
    raw = _read_json(path, "--landmarks")
    if isinstance(raw, dict) and isinstance(raw.get("source_landmarks"), dict):
        raw = raw["source_landmarks"]  # a whole retarget request body is fine too
    if isinstance(raw, dict) and isinstance(raw.get("poses"), dict) and _joint_matrices(raw["poses"]):
        raw = _joint_pose(raw["poses"], args.pose, args.side, path)
    elif args.pose:
        raise CliError(f"--pose: {path} is not a WebXR joint-pose file (no 'poses' of 4x4 matrices)")
    if not isinstance(raw, dict):
        raise CliError(f'--landmarks {path}: expected {{"layout", "side", "fps", "positions"}}')
    if args.side:
        raw = {**raw, "side": args.side}
    if not args.smoothing:
        raw = {**raw, "smoothing": False}
    from pydantic import ValidationError

    from service.api.schemas import SourceLandmarks

    try:
        landmarks = SourceLandmarks.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ()))
        raise CliError(f"--landmarks {path}: {where + ': ' if where else ''}{first['msg']}") from None
    dumped: dict[str, Any] = landmarks.model_dump(mode="json")
    return dumped


def _joint_pose(poses: dict[str, Any], wanted: str | None, side: str | None, path: Path) -> dict[str, Any]:
    """One WebXR joint pose (``{name: {joint: {"matrix": [16 numbers, column-major]}}}``) as a one-frame
    ``webxr-25`` clip: each joint's position is its matrix's translation."""
    names = [name for name, pose in poses.items() if isinstance(pose, dict)]
    if not wanted:
        shown = ", ".join(names[:12])
        raise CliError(f"--landmarks {path} holds joint poses: pick one with --pose ({shown})")
    if wanted not in names:
        raise CliError(f"--pose {wanted}: not in {path} (it has {', '.join(names[:12])})")
    if side is None:
        raise CliError(f"--landmarks {path}: joint poses do not say which hand they are: pass --side")
    pose = poses[wanted]
    try:
        frame = [[float(v) for v in pose[joint]["matrix"][12:15]] for joint in WEBXR_JOINTS]
    except (KeyError, TypeError, ValueError, IndexError):
        raise CliError(f"--pose {wanted}: needs the 25 XRHand joints, each a 16-number matrix") from None
    return {"layout": "webxr-25", "side": side, "fps": 30, "positions": [frame]}


def _read_json(path: Path, what: str) -> Any:
    """The JSON in ``path``, the file of option ``what``; a :class:`CliError` that says what is wrong."""
    try:
        return json.loads(path.read_bytes())
    except FileNotFoundError:
        raise CliError(f"{what} {path}: no such file") from None
    except (OSError, ValueError) as exc:
        raise CliError(f"{what} {path}: not a JSON file ({exc})") from None


def _read(path_text: str, what: str) -> tuple[bytes, str]:
    path = Path(path_text)
    try:
        return path.read_bytes(), path.name
    except FileNotFoundError:
        raise CliError(f"{what} {path}: no such file") from None
    except OSError as exc:
        raise CliError(f"{what} {path}: {exc.strerror or exc}") from None


# -- progress and output -----------------------------------------------------------------------------------
class Reporter:
    """A rich spinner with the current step on an interactive stderr; silent otherwise (and with -q)."""

    def __init__(self, quiet: bool) -> None:
        from rich.console import Console

        self.quiet = quiet
        self.console = Console(stderr=True, highlight=False)
        self._progress: Any = None
        self._task: Any = None

    @contextmanager
    def running(self) -> Iterator[Reporter]:
        from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

        self._progress = Progress(
            SpinnerColumn(),
            TextColumn("{task.description}"),
            TimeElapsedColumn(),
            console=self.console,
            transient=True,
            disable=self.quiet or not self.console.is_terminal,
        )
        with self._progress:
            self._task = self._progress.add_task("starting", total=None)
            yield self
        self._progress = None

    def step(self, text: str) -> None:
        if self._progress is not None:
            self._progress.update(self._task, description=text)

    def say(self, text: str) -> None:
        if not self.quiet:
            self.console.print(text, markup=False, soft_wrap=True)


def _summary(report: Reporter, output: Path, info: dict[str, Any], size: int) -> None:
    """The same lines offline and online: frames, fps and mode, the scores per target hand, warnings."""
    head = f"wrote {output} ({size} bytes)"
    if info.get("times"):  # laid on a stored animation's key times
        head += f": {info['frames']} keys of the target animation, to {info['times'][-1]:.3f} s"
    elif info.get("frames") is not None:
        head += f": {info['frames']} frames at {info.get('fps')} fps"
    if info.get("mode"):
        head += f", mode {info['mode']}"
    report.say(head)
    scores = info.get("scores") or {}
    for side, s in scores.items():
        finger = s.get("s_finger", s.get("s_finger_offdiag"))
        report.say(
            f"  {side}: S_palm {s['s_palm']:.3f}  S_finger {finger:.3f}  "
            f"contact precision {s['contact_precision']:.2f} recall {s['contact_recall']:.2f}"
        )
    if scores:
        report.say(
            "  (mean cosines of the semantic matrices, 1 = the source's; S_finger counts the zero diagonal "
            "as the paper's code does, so 0.95 is its ceiling)"
        )
    for w in info.get("warnings") or []:
        report.say(f"  warning: {w}")


def _write(path: Path, data: bytes) -> None:
    try:
        if str(path) == "-":
            sys.stdout.buffer.write(data)
            sys.stdout.buffer.flush()
            return
        tmp = path.with_name(f".{path.name}.part")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except OSError as exc:
        raise CliError(f"-o {path}: {exc.strerror or exc}") from None


# -- offline -----------------------------------------------------------------------------------------------
def _problem_exit(exc: BaseException) -> CliError | None:
    from service.core.errors import problem_from_exception

    rendered = problem_from_exception(exc)
    if rendered is None:
        return None
    problem = rendered[0]
    code = EXIT_INPUT if int(problem["status"]) < 500 else EXIT_SERVER
    return CliError(f"{problem['title']}: {problem['detail']}", code)


def _offline(args: argparse.Namespace, fmt: str, hands: dict[str, str] | None, report: Reporter) -> int:
    from service.retarget.landmarks import POINTS, positions_array
    from service.settings import Settings
    from service.tasks.registry import init_worker
    from service.tasks.retarget import RetargetTask, RigRef, retarget
    from service.tasks.rigs import register

    logging.getLogger("s2h").setLevel(logging.ERROR)  # what matters is printed below, or in the error
    landmarks = _landmarks(args) if args.landmarks else None
    motion = _motion(args) if landmarks is None else None
    rigs = [("target", *_read(args.source, "TARGET_RIG"))]  # with --landmarks, the one rig is the target
    if landmarks is None:
        rigs = [("source", *_read(args.source, "SOURCE_RIG")), ("target", *_read(args.target, "TARGET_RIG"))]
    settings = Settings()
    try:
        with report.running():
            report.step("loading the ASRN model")
            state = init_worker(str(settings.model), settings.intra_op_threads)
            sides = []
            for what, data, name in rigs:
                report.step(f"registering the {what} rig ({name})")
                try:
                    record = register(state, data, name)["record"]
                except Exception as exc:
                    err = _problem_exit(exc)
                    if err is None:
                        raise
                    raise CliError(f"{what} rig {name}: {err}", err.code) from None
                sides.append((RigRef((what, hashlib.sha256(data).hexdigest()), name), record, data))
            report.step(f"retargeting ({args.mode})")
            options = {
                "mode": args.mode,
                "hands": hands,
                "frame_policy": args.frame_policy or "native",
                "anatomical_clamp": args.anatomical_clamp,
                "keep_contacts": args.keep_contacts,
                "semantic_refinement": args.semantic_refinement,
                "target_animation": _selector(args.target_animation),
            }
            source = None if landmarks is not None else sides[0]
            target = sides[-1]
            if landmarks is not None:
                points = positions_array(landmarks["positions"], POINTS[landmarks["layout"]])
                landmarks = {**landmarks, "positions": points}
            task = RetargetTask(
                source=None if source is None else source[0],
                target=target[0],
                motion=motion,
                outputs=("json", "glb") if fmt == "glb" else ("json",),
                max_frames=settings.max_frames(sync=False),
                sync=False,
                source_landmarks=landmarks,
                **RetargetTask.options(options),
            )
            out = retarget(
                state,
                task,
                None if source is None else source[1],
                target[1],
                None if source is None else source[2],
                target[2],
            )
            report.step("writing")
            data = out[fmt]
            _write(Path(args.output), data)
    except CliError:
        raise
    except Exception as exc:
        err = _problem_exit(exc)
        if err is None:
            raise
        raise err from None
    info = json.loads(out["json"])
    if fmt == "glb":  # the result's warnings, then the GLB writer's repairs: what S2H-Warnings holds
        info["warnings"] = list(out.get("glb_warnings") or info.get("warnings", []))
    _summary(report, Path(args.output), info, len(data))
    return EXIT_OK


# -- remote ------------------------------------------------------------------------------------------------
def _remote(args: argparse.Namespace, fmt: str, hands: dict[str, str] | None, report: Reporter) -> int:
    """The same request on a running service, through the Python client (``clients/python``): both files
    registered (``POST /v1/rigs``), then ``POST /v1/retarget``, or ``/v1/jobs`` for a clip over the server's
    synchronous limit."""
    import httpx
    from s2h_client import JobFailed, JobTimeout, Landmarks, PayloadTooLarge, S2HClient, S2HError, Unreachable

    landmarks = _landmarks(args) if args.landmarks else None
    motion = _motion(args) if landmarks is None else None
    whats = ("target",) if landmarks is not None else ("source", "target")
    files = [_read(args.source, "TARGET_RIG")]
    if landmarks is None:
        files = [_read(args.source, "SOURCE_RIG"), _read(args.target, "TARGET_RIG")]
    key = args.api_key if args.api_key is not None else os.environ.get("S2H_API_KEY", "")
    accept = "glb" if fmt == "glb" else "json"
    fields: dict[str, Any] = {
        "mode": args.mode,
        "anatomical_clamp": args.anatomical_clamp,
        "keep_contacts": args.keep_contacts,
        "semantic_refinement": args.semantic_refinement,
    }
    if hands:
        fields["hands"] = hands
    if args.frame_policy:
        fields["frame_policy"] = args.frame_policy
    if args.target_animation is not None:
        fields["target_animation"] = _selector(args.target_animation)
    last: list[httpx.Response] = []  # the latest answer: its headers carry a GLB's scores and warnings
    http = httpx.Client(
        base_url=args.server.rstrip("/") + "/",
        timeout=args.timeout,
        event_hooks={"response": [last.append]},
    )
    try:
        with report.running(), http, S2HClient(http=http, api_key=key or None) as client:
            ids = []
            for what, (data, name) in zip(whats, files, strict=True):
                report.step(f"uploading the {what} rig ({name})")
                try:
                    ids.append(client.register_rig(data, filename=name).id)
                except Unreachable:
                    raise
                except S2HError as exc:
                    raise CliError(f"{what} rig {name}: {_problem_text(exc)}", _code(exc)) from None
            report.step(f"retargeting ({args.mode})")
            source: Any = Landmarks.model_validate(landmarks) if landmarks is not None else ids[0]
            fps = (landmarks or motion or {}).get("fps")
            try:
                out = client.retarget(source, ids[-1], motion, accept=accept, **fields)  # type: ignore[call-overload]
                info = _answer_info(last[-1], out)
                if isinstance(out, bytes):  # what the GLB does not say: the request's mode and rate
                    info["mode"] = args.mode
                    info["fps"] = fps or info.get("fps")
            except PayloadTooLarge as exc:
                if not exc.problem.get("jobs"):
                    raise
                job = client.submit_job(source, ids[-1], motion, **fields)
                report.step(f"job {job.id[:8]}… {job.status}")
                client.wait_job(job, timeout=args.timeout)
                result = client.job_result(job)  # the stored JSON: the summary for a GLB too
                info = _answer_info(last[-1], result)
                out = client.job_result(job, accept="glb") if accept == "glb" else result
            data = out if isinstance(out, bytes) else last[-1].content
            _write(Path(args.output), data)
    except CliError:
        raise
    except Unreachable as exc:
        raise CliError(f"cannot reach {args.server}: {exc.detail}", EXIT_SERVER) from None
    except (JobFailed, JobTimeout) as exc:
        raise CliError(f"job failed: {_problem_text(exc)}", _code(exc)) from None
    except S2HError as exc:
        raise CliError(_problem_text(exc), _code(exc)) from None
    _summary(report, Path(args.output), info, len(data))
    return EXIT_OK


def _problem_text(exc: Any) -> str:
    return f"{exc.title}: {exc.detail}"


def _code(exc: Any) -> int:
    return EXIT_SERVER if not 400 <= int(exc.status) < 500 else EXIT_INPUT


def _answer_info(response: Any, out: Any) -> dict[str, Any]:
    """What the summary prints, from a JSON result or from a GLB answer (its headers and animation)."""
    if not isinstance(out, bytes):
        return {
            "frames": out.frames,
            "fps": out.fps,
            "times": out.times,
            "mode": out.mode,
            "scores": {side: s.model_dump() for side, s in out.scores.items()},
            "warnings": list(out.warnings),
        }
    info: dict[str, Any] = {"scores": {}, "warnings": []}
    with contextlib.suppress(ValueError, TypeError):
        info["scores"] = json.loads(response.headers.get("s2h-scores") or "{}")
    with contextlib.suppress(ValueError, TypeError):
        info["warnings"] = json.loads(response.headers.get("s2h-warnings") or "[]")
    info.update(_glb_timing(out))
    return info


def _glb_timing(glb: bytes) -> dict[str, Any]:
    """``frames`` and ``fps`` of a GLB's first animation (its first sampler's input accessor)."""
    try:
        (length,) = struct.unpack_from("<I", glb, 12)
        gltf = json.loads(glb[20 : 20 + length])
        accessor = gltf["accessors"][gltf["animations"][0]["samplers"][0]["input"]]
        frames, end = int(accessor["count"]), float(accessor["max"][0])
    except (struct.error, ValueError, KeyError, IndexError, TypeError):
        return {}
    return {"frames": frames, "fps": round((frames - 1) / end, 3) if frames > 1 and end > 0 else None}


# -- entry -------------------------------------------------------------------------------------------------
def run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    def usage(message: str) -> None:
        parser.error(message)  # exits with 2

    if args.landmarks and args.target is not None:
        usage("with --landmarks, give only TARGET_RIG (the landmarks are the source)")
    if not args.landmarks and args.target is None:
        usage("the following arguments are required: TARGET_RIG")
    if not args.landmarks and (args.side or not args.smoothing):
        usage("--side and --no-smoothing go with --landmarks")
    hands = _hands(args.hands, usage)
    fmt = _output_format(args, usage)
    report = Reporter(args.quiet)
    try:
        if args.server:
            return _remote(args, fmt, hands, report)
        return _offline(args, fmt, hands, report)
    except CliError as exc:
        style = "red" if report.console.is_terminal else None
        report.console.print(f"s2h: {exc}", markup=False, soft_wrap=True, style=style)
        return exc.code
    except KeyboardInterrupt:
        report.console.print("s2h: interrupted", markup=False, soft_wrap=True)
        return 130
