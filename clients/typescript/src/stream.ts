/**
 * Live streams (`/v1/stream`, a WebSocket): {@link LiveStream}, opened by `S2HClient.stream`.
 *
 * One answer per frame, in the order the frames were sent: `rotations` (target node → `[x, y, z, w]`, glTF
 * node-local), `translations` for flat hands, `scores` every `scoreEvery` frames; a frame the service could
 * not keep up with comes back `dropped`; one it could not retarget carries `error` (the problem). The key
 * travels in the first message (`api_key`: a browser's WebSocket cannot send headers).
 */
import { BadRequest, NotFound, Overloaded, S2HError, ServerError, Unauthorized, Unprocessable } from "./errors.js";
import type { LandmarkLayout, Mode, Quat, Side, Vec3 } from "./types.js";

/** Where a stream's frames come from: a registered rig (frames of its node rotations) or tracked landmarks. */
export type StreamSource = { rig: string | { id: string } } | { landmarks: { layout: LandmarkLayout; side: Side } };

/** One frame: source node rotations `[x, y, z, w]` (a rig source), or 21 / 25 landmark positions. */
export type StreamFrame = { rotations: Record<string, Quat> } | { positions: Vec3[] };

/** The minimal WebSocket the client needs (the browser's, Node 22's global one, or the `ws` package's). */
export interface WebSocketLike {
  readonly readyState: number;
  send(data: string): void;
  close(code?: number, reason?: string): void;
  addEventListener(type: string, listener: (event: any) => void): void;
}
export type WebSocketConstructor = new (url: string) => WebSocketLike;

export interface StreamOptions {
  /** The frame rate the frames are sent at (default 60). */
  fps?: number;
  /** `"asrn"` (default), `"tbs_copy"`, `"copy"` or `"direction_copy"`. */
  mode?: Mode;
  /** source side → target side (default: the service's mapping). */
  hands?: Partial<Record<Side, Side>>;
  /** Scores in every `scoreEvery`-th answer (0, the default: none). */
  scoreEvery?: number;
  /** `false`: no semantic pass (the fastest decode). */
  semanticRefinement?: boolean;
  keepContacts?: boolean;
  anatomicalClamp?: boolean;
  /** The WebSocket class (default: `globalThis.WebSocket`; Node 20 needs `--experimental-websocket` or `ws`). */
  WebSocket?: WebSocketConstructor;
  /** How long to wait for the stream's `ready`, ms (default 30 000). */
  openTimeoutMs?: number;
}

/** The answer to one frame. */
export interface StreamAnswer {
  seq: number;
  rotations?: Record<string, Quat>;
  translations?: Record<string, Vec3>;
  scores?: Record<string, Record<string, number>>;
  dropped?: boolean;
  /** Why a frame was dropped: `"behind"` (more than `S2H_STREAM_MAX_BEHIND` waited) or `"busy"` (the pool). */
  reason?: string;
  error?: Record<string, unknown>;
}

/** The stream was closed by the service (`code`, `reason`) without a problem message. */
export class StreamClosed extends S2HError {
  readonly code: number;
  readonly reason: string;

  constructor(code: number, reason: string) {
    super({ status: 0, title: "Stream closed", detail: `close code ${code}: ${reason || "(none)"}` });
    this.code = code;
    this.reason = reason;
  }
}

/** The typed error of a problem the stream sent before closing (`{"type": "error", "status", ...}`). */
function problemError(problem: Record<string, unknown>): S2HError {
  const status = typeof problem["status"] === "number" ? problem["status"] : 500;
  const fields = {
    status,
    title: String(problem["title"] ?? "Stream error"),
    detail: String(problem["detail"] ?? ""),
    type: String(problem["problem"] ?? "about:blank"),
  };
  if (status === 503) return new Overloaded(fields, problem, null);
  const Class = { 400: BadRequest, 401: Unauthorized, 403: Unauthorized, 404: NotFound, 422: Unprocessable }[status]
    ?? (status >= 500 ? ServerError : BadRequest);
  return new Class(fields, problem);
}

function closedError(code: number, reason: string): S2HError {
  return code === 1008 ? new Unauthorized({ status: 401, title: "Unauthorized", detail: reason }) : new StreamClosed(code, reason);
}

const OPEN = 1;

/**
 * An open stream. `send` frames and read the answers with `for await (const answer of stream)`, or `frame`
 * to send one and wait for its answer. `targetNodes` names the nodes every answer rotates.
 *
 * ```ts
 * const live = await s2h.stream(target, { landmarks: { layout: "mediapipe-21", side: "left" } }, { fps: 30 });
 * live.send({ positions });                       // each tracked frame
 * for await (const answer of live) avatar.pose(answer.rotations);
 * ```
 */
export class LiveStream implements AsyncIterable<StreamAnswer> {
  readonly targetNodes: string[];
  readonly ready: Record<string, unknown>;
  private seq = 0;
  private readonly answers: StreamAnswer[] = [];
  private readonly waiting: Array<{ resolve: (a: StreamAnswer | null) => void; reject: (e: unknown) => void }> = [];
  private ended: { error: S2HError | null } | null = null;
  private problem: S2HError | null = null;
  private closing = false;

  /** @internal use `S2HClient.stream` */
  constructor(private readonly ws: WebSocketLike, ready: Record<string, unknown>) {
    this.ready = ready;
    this.targetNodes = Array.isArray(ready["target_nodes"]) ? (ready["target_nodes"] as string[]) : [];
  }

  /** @internal */
  onMessage(data: Record<string, unknown>): void {
    if (data["type"] === "error") {
      this.problem = problemError(data);
      return;
    }
    const answer = data as unknown as StreamAnswer;
    const next = this.waiting.shift();
    if (next) next.resolve(answer);
    else this.answers.push(answer);
  }

  /** @internal */
  onClose(code: number, reason: string): void {
    const error = this.problem ?? (code === 1000 || this.closing ? null : closedError(code, reason));
    this.ended = { error };
    for (const w of this.waiting.splice(0)) {
      if (error) w.reject(error);
      else w.resolve(null);
    }
  }

  /** Send one frame; resolves to its `seq` (numbered from 0 unless given). */
  send(frame: StreamFrame, seq?: number): number {
    const n = seq ?? this.seq;
    this.seq = n + 1;
    if (this.ws.readyState !== OPEN) throw this.ended?.error ?? new StreamClosed(0, "the stream is not open");
    this.ws.send(JSON.stringify({ seq: n, ...frame }));
    return n;
  }

  /** The next answer; null once the stream closed normally; throws the problem it closed with. */
  next(): Promise<StreamAnswer | null> {
    const answer = this.answers.shift();
    if (answer) return Promise.resolve(answer);
    if (this.ended) return this.ended.error ? Promise.reject(this.ended.error) : Promise.resolve(null);
    return new Promise((resolve, reject) => this.waiting.push({ resolve, reject }));
  }

  /** Send one frame and wait for its answer. */
  async frame(frame: StreamFrame): Promise<StreamAnswer> {
    this.send(frame);
    const answer = await this.next();
    if (answer === null) throw new StreamClosed(1000, "the stream closed before the answer");
    return answer;
  }

  async *[Symbol.asyncIterator](): AsyncIterator<StreamAnswer> {
    for (;;) {
      const answer = await this.next();
      if (answer === null) return;
      yield answer;
    }
  }

  /** Close the stream (answers still unread are kept for {@link next}). */
  close(): void {
    this.closing = true;
    this.ws.close(1000, "done");
  }
}

/** Connect, send the first message, wait for `ready` (or throw the problem the service closed with). */
export function openStream(url: string, start: Record<string, unknown>, options: StreamOptions): Promise<LiveStream> {
  const Ctor = options.WebSocket ?? (globalThis as { WebSocket?: WebSocketConstructor }).WebSocket;
  if (Ctor === undefined) {
    throw new TypeError("no WebSocket class: Node 20 needs --experimental-websocket, or pass options.WebSocket (e.g. from the ws package)");
  }
  const ws = new Ctor(url);
  return new Promise((resolve, reject) => {
    let stream: LiveStream | null = null;
    let problem: S2HError | null = null;
    const timer = setTimeout(() => {
      ws.close(1000, "no ready");
      reject(new StreamClosed(0, `no ready within ${options.openTimeoutMs ?? 30_000} ms`));
    }, options.openTimeoutMs ?? 30_000);
    ws.addEventListener("open", () => ws.send(JSON.stringify(start)));
    ws.addEventListener("message", (event: { data: unknown }) => {
      const data = JSON.parse(String(event.data)) as Record<string, unknown>;
      if (stream) return stream.onMessage(data);
      if (data["type"] === "ready") {
        clearTimeout(timer);
        stream = new LiveStream(ws, data);
        resolve(stream);
      } else if (data["type"] === "error") {
        problem = problemError(data);
      }
    });
    ws.addEventListener("close", (event: { code: number; reason: string }) => {
      clearTimeout(timer);
      if (stream) stream.onClose(event.code, event.reason);
      else reject(problem ?? closedError(event.code, event.reason));
    });
  });
}

/** The stream's first message. */
export function startMessage(
  targetRig: string,
  source: StreamSource,
  options: StreamOptions,
  apiKey: string | null,
): Record<string, unknown> {
  const wire =
    "rig" in source ? { rig: typeof source.rig === "string" ? source.rig : source.rig.id } : { landmarks: source.landmarks };
  const start: Record<string, unknown> = { target_rig: targetRig, source: wire, fps: options.fps ?? 60, mode: options.mode ?? "asrn" };
  if (options.hands !== undefined) start["hands"] = options.hands;
  if (options.scoreEvery !== undefined) start["score_every"] = options.scoreEvery;
  if (options.semanticRefinement !== undefined) start["semantic_refinement"] = options.semanticRefinement;
  if (options.keepContacts !== undefined) start["keep_contacts"] = options.keepContacts;
  if (options.anatomicalClamp !== undefined) start["anatomical_clamp"] = options.anatomicalClamp;
  if (apiKey) start["api_key"] = apiKey;
  return start;
}

/** `ws(s)://host/prefix/v1/stream` for an `http(s)://host/prefix` base URL. */
export function streamUrl(baseUrl: string): string {
  return baseUrl.replace(/\/+$/, "").replace(/^http(s?):/, "ws$1:") + "/v1/stream";
}
