/**
 * Errors built from the service's `application/problem+json` bodies (RFC 9457).
 *
 *     S2HError            type, title, status, detail, instance, problem (the whole body)
 *     ├── BadRequest      400, and any other 4xx without its own class (406, 412, 415, …)
 *     ├── Unauthorized    401/403: missing or unknown API key
 *     ├── NotFound        404: unknown rig or job (or another tenant's)
 *     ├── Conflict        409: e.g. a job result asked for before the job succeeded
 *     ├── PayloadTooLarge 413: upload too large, or a clip too long for /v1/retarget (use jobs)
 *     ├── Unprocessable   422: well-formed but unusable input
 *     ├── Overloaded      503: the service cannot take it now; `retryAfter` seconds
 *     ├── ServerError     500 and any other 5xx
 *     ├── JobFailed       a job ended `failed` (its own problem is the error)
 *     └── JobTimeout      `waitJob` gave up
 *
 * Network failures (fetch rejections, timeouts) are not wrapped: they are rethrown once retries are spent.
 */
import type { Job, Problem } from "./types.js";

export class S2HError extends Error {
  readonly status: number;
  readonly type: string;
  readonly title: string;
  readonly detail: string;
  readonly instance: string | null;
  /** The whole problem body, extension members included (e.g. `jobs` on a 413 for a long clip). */
  readonly problem: Record<string, unknown>;

  constructor(problem: { status: number; title: string; detail: string; type?: string; instance?: string | null }, body: Record<string, unknown> = {}) {
    super(`${problem.status} ${problem.title}: ${problem.detail}`);
    this.name = new.target.name;
    this.status = problem.status;
    this.title = problem.title;
    this.detail = problem.detail;
    this.type = problem.type ?? "about:blank";
    this.instance = problem.instance ?? null;
    this.problem = body;
  }
}

export class BadRequest extends S2HError {}
export class Unauthorized extends S2HError {}
export class NotFound extends S2HError {}
export class Conflict extends S2HError {}
export class PayloadTooLarge extends S2HError {}
export class Unprocessable extends S2HError {}
export class ServerError extends S2HError {}

export class Overloaded extends S2HError {
  /** The server's `Retry-After`, in seconds (null when it sent none). */
  readonly retryAfter: number | null;

  constructor(problem: ConstructorParameters<typeof S2HError>[0], body: Record<string, unknown>, retryAfter: number | null) {
    super(problem, body);
    this.retryAfter = retryAfter;
  }
}

export class JobFailed extends S2HError {
  readonly job: Job;

  constructor(job: Job) {
    const error: Problem | null | undefined = job.error;
    super(
      {
        status: error?.status ?? 500,
        title: error?.title ?? "Job failed",
        detail: error?.detail ?? `job ${job.id} failed`,
        type: error?.type ?? "about:blank",
        instance: error?.instance ?? null,
      },
      (error ?? {}) as Record<string, unknown>,
    );
    this.job = job;
  }
}

export class JobTimeout extends S2HError {
  readonly job: Job;

  constructor(job: Job, timeoutMs: number) {
    super({ status: 0, title: "Timed out waiting for the job", detail: `job ${job.id} is still ${job.status} after ${timeoutMs} ms` });
    this.job = job;
  }
}

const BY_STATUS: Record<number, typeof S2HError> = {
  400: BadRequest,
  401: Unauthorized,
  403: Unauthorized,
  404: NotFound,
  409: Conflict,
  413: PayloadTooLarge,
  422: Unprocessable,
};

/** Seconds from a `Retry-After` header (delta-seconds or an HTTP date); null when absent or unreadable. */
export function parseRetryAfter(value: string | null): number | null {
  if (value === null || value.trim() === "") return null;
  const seconds = Number(value.trim());
  if (Number.isFinite(seconds)) return Math.max(0, seconds);
  const when = Date.parse(value);
  return Number.isNaN(when) ? null : Math.max(0, (when - Date.now()) / 1000);
}

/** The typed error for a non-success response; the body need not be a problem (a proxy's page). */
export async function errorFromResponse(response: Response): Promise<S2HError> {
  const text = await response.text().catch(() => "");
  let body: Record<string, unknown> = {};
  try {
    const parsed: unknown = JSON.parse(text);
    if (parsed !== null && typeof parsed === "object" && !Array.isArray(parsed)) body = parsed as Record<string, unknown>;
  } catch {
    // not JSON
  }
  const str = (v: unknown): string | undefined => (typeof v === "string" && v !== "" ? v : undefined);
  const title = str(body["title"]) ?? (response.statusText || "HTTP error");
  const problem = {
    status: response.status,
    title,
    detail: str(body["detail"]) ?? (Object.keys(body).length ? title : text.slice(0, 500) || title),
    type: str(body["type"]) ?? "about:blank",
    instance: str(body["instance"]) ?? null,
  };
  if (response.status === 503) return new Overloaded(problem, body, parseRetryAfter(response.headers.get("retry-after")));
  const Class = BY_STATUS[response.status] ?? (response.status >= 500 ? ServerError : BadRequest);
  return new Class(problem, body);
}
