/** `S2HClient`: the s2h HTTP contract as typed, promise-returning methods over `fetch`. */
import { JobFailed, JobTimeout, errorFromResponse, parseRetryAfter } from "./errors.js";
import { openStream, startMessage, streamUrl } from "./stream.js";
import type { LiveStream, StreamOptions, StreamSource } from "./stream.js";
import { isLandmarks } from "./types.js";
import type { FramePolicy, Job, Landmarks, Mode, Motion, RetargetResult, Rig, RigOverrides, Side } from "./types.js";

/** Options of {@link S2HClient}; every field has a default in {@link S2H_CLIENT_DEFAULTS}. */
export interface S2HClientOptions {
  /** Where the service is, e.g. `"https://s2h.example.com"` (a path prefix is kept). */
  baseUrl?: string;
  /** Sent as `Authorization: Bearer <apiKey>`; null for a service in open mode. */
  apiKey?: string | null;
  /** The `fetch` to use (default: the global one; inject one for tests or proxies). */
  fetch?: typeof globalThis.fetch;
  /** Per-request time limit in milliseconds. */
  timeoutMs?: number;
  /** Retries after the first try, for idempotent calls only (GET, DELETE, `registerRig`, `submitJob`). */
  retries?: number;
  /** First backoff in milliseconds when the server sends no `Retry-After`; doubles per retry. */
  backoffMs?: number;
  maxBackoffMs?: number;
  /** A `Retry-After` longer than this (seconds) is not waited for: the error is thrown. */
  maxRetryAfterS?: number;
  /** Extra headers sent with every request. */
  headers?: Record<string, string>;
}

export const S2H_CLIENT_DEFAULTS: Required<S2HClientOptions> = {
  baseUrl: "http://127.0.0.1:8000",
  apiKey: null,
  fetch: (input, init) => globalThis.fetch(input, init),
  timeoutMs: 60_000,
  retries: 3,
  backoffMs: 500,
  maxBackoffMs: 8_000,
  maxRetryAfterS: 60,
  headers: {},
};

export type Accept = "json" | "glb";
export type RigRef = string | { id: string };
export type JobRef = string | { id: string };

export interface RetargetOptions {
  /** `"asrn"` (default, the network), `"tbs_copy"`, `"copy"` or `"direction_copy"`. */
  mode?: Mode;
  /** source side → target side (default: the service's mapping). */
  hands?: Partial<Record<Side, Side>>;
  /**
   * Mode asrn only: `"native"` runs the network on the clip's own frames, `"resample"` at its 5 fps training
   * rate and slerps back (default: the service's).
   */
  framePolicy?: FramePolicy;
  /**
   * The name or index of an animation stored in the target rig's file (`rig.animations`) whose fingers to fix
   * in place: the answer is that animation with the retargeted fingers at its key times (`result.times`,
   * seconds), every other channel kept as stored.
   */
  targetAnimation?: string | number;
}

export interface WaitJobOptions {
  /** Give up (throw {@link JobTimeout}) after this long; default 600 000 ms. */
  timeoutMs?: number;
  /** Poll interval; default: the server's `Retry-After` (1 s without one). */
  pollIntervalMs?: number;
}

const MEDIA: Record<Accept, string> = { json: "application/json", glb: "model/gltf-binary" };
const RETRY_STATUSES = new Set([502, 503, 504]);

interface Call {
  method: "GET" | "POST" | "PATCH" | "DELETE";
  path: string;
  /** may be retried: GET, DELETE, POST /v1/rigs (content-addressed) and POST /v1/jobs (Idempotency-Key) */
  idempotent: boolean;
  ok: number[];
  body?: BodyInit;
  headers?: Record<string, string>;
}

/** 128 random bits as hex (`crypto.getRandomValues` works in insecure browser contexts too). */
function randomKey(): string {
  const bytes = crypto.getRandomValues(new Uint8Array(16));
  return Array.from(bytes, (b) => b.toString(16).padStart(2, "0")).join("");
}

const sleep = (ms: number): Promise<void> => new Promise((resolve) => setTimeout(resolve, ms));
const idOf = (ref: RigRef | JobRef): string => encodeURIComponent(typeof ref === "string" ? ref : ref.id);

function sniff(bytes: Uint8Array, filename: string | undefined): { filename: string; type: string } {
  const ext = filename?.toLowerCase().match(/\.[a-z0-9]+$/)?.[0];
  if (filename !== undefined) {
    const type = ext === ".glb" || ext === ".vrm" ? "model/gltf-binary" : ext === ".gltf" ? "model/gltf+json" : "application/octet-stream";
    return { filename, type };
  }
  if (bytes[0] === 0x67 && bytes[1] === 0x6c && bytes[2] === 0x54 && bytes[3] === 0x46) return { filename: "rig.glb", type: "model/gltf-binary" };
  const firstChar = bytes.find((b) => b !== 0x20 && b !== 0x0a && b !== 0x0d && b !== 0x09);
  if (firstChar === 0x7b) return { filename: "rig.gltf", type: "model/gltf+json" };
  return { filename: "rig.fbx", type: "application/octet-stream" };
}

/**
 * Client for the s2h service. Works in browsers and Node ≥ 20 (global `fetch`, `FormData`, `Blob`).
 *
 * ```ts
 * const s2h = new S2HClient({ baseUrl: "http://127.0.0.1:8000", apiKey });
 * const source = await s2h.registerRig(await readFile("hand_l.gltf"), { filename: "hand_l.gltf" });
 * const result = await s2h.retarget(source, target, motionFromPose(pose), { mode: "asrn" });
 * ```
 */
export class S2HClient {
  readonly options: Readonly<Required<S2HClientOptions>>;

  constructor(options: S2HClientOptions = {}) {
    this.options = { ...S2H_CLIENT_DEFAULTS, ...options };
  }

  // -- rigs ------------------------------------------------------------------------------------------------
  /**
   * Upload a rig (GLB, glTF with embedded buffers, VRM, FBX) as bytes or a `Blob`/`File`.
   * The same bytes always give the same rig (201 first, 200 after), so this call is retried like a GET.
   */
  async registerRig(file: Blob | ArrayBuffer | ArrayBufferView, options: { name?: string; filename?: string } = {}): Promise<Rig> {
    let blob: Blob;
    let filename = options.filename ?? (typeof File !== "undefined" && file instanceof File ? file.name : undefined);
    if (file instanceof Blob && file.type && filename !== undefined) {
      blob = file;
    } else {
      const bytes =
        file instanceof Blob
          ? new Uint8Array(await file.arrayBuffer())
          : file instanceof ArrayBuffer
            ? new Uint8Array(file)
            : new Uint8Array(file.buffer, file.byteOffset, file.byteLength);
      const sniffed = sniff(bytes, filename);
      filename = sniffed.filename;
      blob = new Blob([bytes as Uint8Array<ArrayBuffer>], { type: sniffed.type });
    }
    const form = new FormData();
    form.append("file", blob, filename);
    if (options.name !== undefined) form.append("name", options.name);
    return this.json<Rig>({ method: "POST", path: "/v1/rigs", idempotent: true, ok: [200, 201], body: form });
  }

  getRig(rig: RigRef): Promise<Rig> {
    return this.json<Rig>({ method: "GET", path: `/v1/rigs/${idOf(rig)}`, idempotent: true, ok: [200] });
  }

  /** This tenant's rigs. */
  async listRigs(): Promise<Rig[]> {
    const list = await this.json<{ data: Rig[]; count: number }>({ method: "GET", path: "/v1/rigs", idempotent: true, ok: [200] });
    return list.data;
  }

  /** The original upload, byte for byte. */
  async getRigFile(rig: RigRef): Promise<Uint8Array> {
    const response = await this.send({ method: "GET", path: `/v1/rigs/${idOf(rig)}/file`, idempotent: true, ok: [200] });
    return new Uint8Array(await response.arrayBuffer());
  }

  async deleteRig(rig: RigRef): Promise<void> {
    await this.send({ method: "DELETE", path: `/v1/rigs/${idOf(rig)}`, idempotent: true, ok: [204] });
  }

  /** Rotate fingers' splay/bend axes about their twist axis: `{ left: { thumb: 12.5 } }` (degrees). Not retried. */
  patchRig(rig: RigRef, overrides: RigOverrides, options: { ifMatch?: string } = {}): Promise<Rig> {
    const body: Record<string, Record<string, { splay_rotation_deg: number }>> = {};
    for (const [side, fingers] of Object.entries(overrides)) {
      const out: Record<string, { splay_rotation_deg: number }> = {};
      for (const [finger, value] of Object.entries(fingers ?? {})) {
        out[finger] = typeof value === "number" ? { splay_rotation_deg: value } : value;
      }
      body[side] = out;
    }
    const headers: Record<string, string> = { "Content-Type": "application/json" };
    if (options.ifMatch !== undefined) headers["If-Match"] = options.ifMatch;
    return this.json<Rig>({
      method: "PATCH",
      path: `/v1/rigs/${idOf(rig)}`,
      idempotent: false,
      ok: [200],
      body: JSON.stringify({ overrides: body }),
      headers,
    });
  }

  // -- retarget --------------------------------------------------------------------------------------------
  /**
   * Retarget a clip synchronously: the result as JSON (default) or, with `accept: "glb"`, the target rig with
   * one animation as GLB bytes. Not retried. Clips longer than the service's synchronous limit throw
   * {@link PayloadTooLarge}: use {@link submitJob}.
   */
  retarget(sourceRig: RigRef, targetRig: RigRef, motion: Motion, options?: RetargetOptions & { accept?: "json" }): Promise<RetargetResult>;
  retarget(sourceRig: RigRef, targetRig: RigRef, motion: Motion, options: RetargetOptions & { accept: "glb" }): Promise<Uint8Array>;
  /** Tracked positions as the source: a {@link Landmarks} in place of the rig, and no motion. */
  retarget(landmarks: Landmarks, targetRig: RigRef, options?: RetargetOptions & { accept?: "json" }): Promise<RetargetResult>;
  retarget(landmarks: Landmarks, targetRig: RigRef, options: RetargetOptions & { accept: "glb" }): Promise<Uint8Array>;
  async retarget(
    source: RigRef | Landmarks,
    targetRig: RigRef,
    third?: Motion | (RetargetOptions & { accept?: Accept }),
    fourth: RetargetOptions & { accept?: Accept } = {},
  ): Promise<RetargetResult | Uint8Array> {
    const [motion, options] = isLandmarks(source) ? [undefined, (third ?? {}) as typeof fourth] : [third as Motion, fourth];
    const accept = options.accept ?? "json";
    const response = await this.send({
      method: "POST",
      path: "/v1/retarget",
      idempotent: false,
      ok: [200],
      body: JSON.stringify(retargetBody(source, targetRig, motion, options)),
      headers: { "Content-Type": "application/json", Accept: MEDIA[accept] },
    });
    return readResult(response, accept);
  }

  // -- jobs ------------------------------------------------------------------------------------------------
  /**
   * Start an asynchronous retarget (same arguments as {@link retarget}). The request carries an
   * `Idempotency-Key` (`idempotencyKey`, or a fresh random one), so it is retried like a GET: a repeated
   * submission answers the job the first one created.
   */
  submitJob(sourceRig: RigRef, targetRig: RigRef, motion: Motion, options?: RetargetOptions & { idempotencyKey?: string }): Promise<Job>;
  submitJob(landmarks: Landmarks, targetRig: RigRef, options?: RetargetOptions & { idempotencyKey?: string }): Promise<Job>;
  submitJob(
    source: RigRef | Landmarks,
    targetRig: RigRef,
    third?: Motion | (RetargetOptions & { idempotencyKey?: string }),
    fourth: RetargetOptions & { idempotencyKey?: string } = {},
  ): Promise<Job> {
    const [motion, options] = isLandmarks(source) ? [undefined, (third ?? {}) as typeof fourth] : [third as Motion, fourth];
    return this.json<Job>({
      method: "POST",
      path: "/v1/jobs",
      idempotent: true,
      ok: [202],
      body: JSON.stringify(retargetBody(source, targetRig, motion, options)),
      headers: { "Content-Type": "application/json", "Idempotency-Key": options.idempotencyKey ?? randomKey() },
    });
  }

  getJob(job: JobRef): Promise<Job> {
    return this.json<Job>({ method: "GET", path: `/v1/jobs/${idOf(job)}`, idempotent: true, ok: [200] });
  }

  /**
   * Poll until the job is done, waiting `Retry-After` (or `pollIntervalMs`) between polls. Resolves with the
   * succeeded job; throws {@link JobFailed} if it failed and {@link JobTimeout} after `timeoutMs`.
   */
  async waitJob(job: JobRef, options: WaitJobOptions = {}): Promise<Job> {
    const timeoutMs = options.timeoutMs ?? 600_000;
    const deadline = Date.now() + timeoutMs;
    for (;;) {
      const response = await this.send({ method: "GET", path: `/v1/jobs/${idOf(job)}`, idempotent: true, ok: [200] });
      const current = (await response.json()) as Job;
      if (current.status === "succeeded") return current;
      if (current.status === "failed") throw new JobFailed(current);
      const remaining = deadline - Date.now();
      if (remaining <= 0) throw new JobTimeout(current, timeoutMs);
      const hint = parseRetryAfter(response.headers.get("retry-after"));
      await sleep(Math.min(options.pollIntervalMs ?? (hint === null ? 1000 : hint * 1000), remaining));
    }
  }

  /** A succeeded job's result ({@link Conflict} while it is queued or running, or when it failed). */
  jobResult(job: JobRef, options?: { accept?: "json" }): Promise<RetargetResult>;
  jobResult(job: JobRef, options: { accept: "glb" }): Promise<Uint8Array>;
  async jobResult(job: JobRef, options: { accept?: Accept } = {}): Promise<RetargetResult | Uint8Array> {
    const accept = options.accept ?? "json";
    const response = await this.send({
      method: "GET",
      path: `/v1/jobs/${idOf(job)}/result`,
      idempotent: true,
      ok: [200],
      headers: { Accept: MEDIA[accept] },
    });
    return readResult(response, accept);
  }

  // -- live stream -----------------------------------------------------------------------------------------
  /**
   * Open a live stream onto `targetRig` (`/v1/stream`): from a registered rig (`{ rig }`, frames of its node
   * rotations) or tracked landmarks (`{ landmarks: { layout, side } }`, frames of positions). Resolves once
   * the service answered `ready`; throws the typed error of its problem otherwise (a bad key:
   * {@link Unauthorized}). The key goes in the first message, so this works in browsers.
   */
  stream(targetRig: RigRef, source: StreamSource, options: StreamOptions = {}): Promise<LiveStream> {
    const start = startMessage(typeof targetRig === "string" ? targetRig : targetRig.id, source, options, this.options.apiKey);
    return openStream(streamUrl(this.options.baseUrl), start, options);
  }

  // -- transport -------------------------------------------------------------------------------------------
  private async json<T>(call: Call): Promise<T> {
    return (await (await this.send(call)).json()) as T;
  }

  private url(path: string): string {
    return this.options.baseUrl.replace(/\/+$/, "") + path;
  }

  private delay(attempt: number, retryAfterS: number | null): number | null {
    if (attempt >= this.options.retries) return null;
    if (retryAfterS !== null) return retryAfterS <= this.options.maxRetryAfterS ? retryAfterS * 1000 : null;
    return Math.min(this.options.maxBackoffMs, this.options.backoffMs * 2 ** attempt);
  }

  private async send(call: Call): Promise<Response> {
    const headers: Record<string, string> = { ...this.options.headers, ...call.headers };
    if (this.options.apiKey) headers["Authorization"] = `Bearer ${this.options.apiKey}`;
    for (let attempt = 0; ; attempt++) {
      let response: Response;
      try {
        const init: RequestInit = { method: call.method, headers, signal: AbortSignal.timeout(this.options.timeoutMs) };
        if (call.body !== undefined) init.body = call.body;
        response = await this.options.fetch(this.url(call.path), init);
      } catch (error) {
        const wait = call.idempotent ? this.delay(attempt, null) : null;
        if (wait === null) throw error;
        await sleep(wait);
        continue;
      }
      if (call.ok.includes(response.status)) return response;
      const retryable = call.idempotent && RETRY_STATUSES.has(response.status);
      const wait = retryable ? this.delay(attempt, parseRetryAfter(response.headers.get("retry-after"))) : null;
      const error = await errorFromResponse(response);
      if (wait === null) throw error;
      await sleep(wait);
    }
  }
}

function retargetBody(
  source: RigRef | Landmarks,
  targetRig: RigRef,
  motion: Motion | undefined,
  options: RetargetOptions,
): Record<string, unknown> {
  const target_rig = typeof targetRig === "string" ? targetRig : targetRig.id;
  const body: Record<string, unknown> = isLandmarks(source)
    ? { target_rig, source_landmarks: source }
    : { source_rig: typeof source === "string" ? source : source.id, target_rig, motion };
  if (!isLandmarks(source) && motion === undefined) throw new TypeError("a source rig needs a motion");
  body["mode"] = options.mode ?? "asrn";
  if (options.hands !== undefined) body["hands"] = options.hands;
  if (options.framePolicy !== undefined) body["frame_policy"] = options.framePolicy;
  if (options.targetAnimation !== undefined) body["target_animation"] = options.targetAnimation;
  return body;
}

async function readResult(response: Response, accept: Accept): Promise<RetargetResult | Uint8Array> {
  if (accept === "glb") return new Uint8Array(await response.arrayBuffer());
  return (await response.json()) as RetargetResult;
}
