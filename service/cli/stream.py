"""``s2h stream``: a live stream on a running service (``/v1/stream``), JSON lines in, JSON lines out.

Each line of stdin is one frame, ``{"rotations": {source node: [x, y, z, w]}}`` (with ``--source-rig``) or
``{"positions": [[x, y, z], ...]}`` (with ``--landmarks``), ``"seq"`` optional (numbered from 0 when
absent); each line of stdout is the service's answer to one frame, in order. At most ``--window`` frames
are in flight (never more than the service keeps waiting), so a recorded clip piped in is answered whole.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import IO, Any

from service.cli.retarget import EXIT_INPUT, EXIT_OK, EXIT_SERVER, SIDES, CliError, _hands

LAYOUTS = ("mediapipe-21", "webxr-25")


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "stream",
        help="stream frames (JSON lines on stdin) through a running service; answers on stdout",
        description="Retarget a live stream on a running s2h service (/v1/stream): each stdin line a frame "
        '({"rotations": {node: [x, y, z, w]}} or {"positions": [[x, y, z], ...]}, "seq" optional), each '
        "stdout line its answer, in order.",
        epilog="exit codes: 0 ok, 1 bad input, 2 usage, 3 server/network unavailable",
    )
    p.add_argument("target", metavar="TARGET_RIG", help="rig id on the server, or a rig file to register")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--source-rig", metavar="RIG", help="source rig id, or a rig file to register")
    source.add_argument("--landmarks", choices=LAYOUTS, help="frames are landmark positions in this layout")
    p.add_argument("--side", choices=SIDES, help="with --landmarks: the hand's anatomical side")
    p.add_argument("--server", default="http://127.0.0.1:8000", help="the service (default %(default)s)")
    p.add_argument("--api-key", default=None, help="bearer key (default: $S2H_API_KEY)")
    p.add_argument("--fps", type=float, default=60.0, help="the stream's frame rate (default %(default)s)")
    p.add_argument("--mode", default="asrn", choices=("asrn", "tbs_copy", "copy", "direction_copy"))
    p.add_argument("--hands", nargs="+", metavar="SRC:DST", help="hand mapping, e.g. left:right")
    p.add_argument("--score-every", type=int, default=0, metavar="N", help="scores in every Nth answer")
    p.add_argument("--fast", action="store_true", help='"semantic_refinement": false (no semantic pass)')
    p.add_argument("--window", type=int, default=2, metavar="N", help="frames in flight (default 2)")
    return p


def _rig_id(client: Any, ref: str) -> str:
    """``ref`` as it is (an id), or the id of the file it names, registered (idempotent)."""
    path = Path(ref)
    if not path.is_file():
        return ref
    return str(client.register_rig(path.read_bytes(), filename=path.name).id)


def _frame(line: str, number: int, seq: int) -> tuple[int, dict[str, Any]]:
    try:
        data = json.loads(line)
    except json.JSONDecodeError as exc:
        raise CliError(f"stdin line {number}: not JSON ({exc.msg}); one frame object per line") from None
    if not isinstance(data, dict) or ("rotations" in data) == ("positions" in data):
        raise CliError(
            f'stdin line {number}: a frame is {{"rotations": {{node: [x, y, z, w]}}}} or '
            '{"positions": [[x, y, z], ...]}'
        )
    return int(data.get("seq", seq)), data


def stream_lines(live: Any, lines: IO[str], out: IO[str], window: int) -> int:
    """Send each line of ``lines`` as a frame, write each answer to ``out``; the frames answered."""
    in_flight = answered = seq = 0
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        seq, frame = _frame(line, number, seq)
        live.send(frame.get("rotations"), positions=frame.get("positions"), seq=seq)
        seq, in_flight = seq + 1, in_flight + 1
        while in_flight >= window:
            out.write(json.dumps(_wire(live.recv())) + "\n")
            out.flush()
            in_flight, answered = in_flight - 1, answered + 1
    for _ in range(in_flight):
        out.write(json.dumps(_wire(live.recv())) + "\n")
        answered += 1
    out.flush()
    return answered


def _wire(answer: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"seq": answer.seq}
    for name in ("rotations", "translations", "scores", "error", "reason"):
        value = getattr(answer, name)
        if value:
            out[name] = value
    if answer.dropped:
        out["dropped"] = True
    return out


def run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    if args.landmarks and not args.side:
        parser.error("--landmarks needs --side (the hand's anatomical side)")
    if args.window < 1:
        parser.error("--window must be at least 1")
    hands = _hands(args.hands, parser.error)
    from s2h_client import S2HClient, S2HError, StreamClosed, Unreachable

    key = args.api_key if args.api_key is not None else os.environ.get("S2H_API_KEY", "")
    options: dict[str, Any] = {"mode": args.mode, "hands": hands, "score_every": args.score_every or None}
    if args.fast:
        options["semantic_refinement"] = False
    try:
        with S2HClient(args.server, api_key=key or None) as client:
            target = _rig_id(client, args.target)
            source = _rig_id(client, args.source_rig) if args.source_rig else None
            landmarks = (args.landmarks, args.side) if args.landmarks else None
            opened = client.stream(target, source_rig=source, landmarks=landmarks, fps=args.fps, **options)
            with opened as live:
                window = min(args.window, int(live.ready.get("max_behind", 0)) + 1)
                stream_lines(live, sys.stdin, sys.stdout, window)
    except CliError as exc:
        sys.stderr.write(f"s2h: {exc}\n")
        return exc.code
    except Unreachable as exc:
        sys.stderr.write(f"s2h: cannot reach {args.server}: {exc.detail}\n")
        return EXIT_SERVER
    except OSError as exc:  # the socket: refused, reset
        sys.stderr.write(f"s2h: cannot stream to {args.server}: {exc}\n")
        return EXIT_SERVER
    except (StreamClosed, S2HError) as exc:
        sys.stderr.write(f"s2h: {exc.title}: {exc.detail}\n")
        return EXIT_SERVER if exc.status >= 500 or exc.status == 0 else EXIT_INPUT
    return EXIT_OK
