// Thin fetch wrapper over the s2h HTTP contract (docs/api.md). Errors are RFC 9457 problem bodies; their
// `detail` is what the page shows.

export const GLB = 'model/gltf-binary';

export class ApiError extends Error {
  constructor(status, detail, problem) {
    super(detail);
    this.status = status;
    this.problem = problem;
  }
}

export class Api {
  /** @param {URL} base the service root (the page is served at <base>preview) */
  constructor(base, keyProvider) {
    this.base = base;
    this.keyProvider = keyProvider;
  }

  async request(path, { method = 'GET', body, headers = {}, accept } = {}) {
    const h = new Headers(headers);
    const key = this.keyProvider();
    if (key) h.set('Authorization', `Bearer ${key}`);
    if (accept) h.set('Accept', accept);
    let res;
    try {
      res = await fetch(new URL(path, this.base), { method, body, headers: h });
    } catch (err) {
      throw new ApiError(0, `the service did not answer (${err.message})`);
    }
    if (!res.ok) {
      let detail = `${res.status} ${res.statusText}`;
      let problem = null;
      try {
        problem = await res.json();
        if (problem && problem.detail) detail = `${problem.title || res.status}: ${problem.detail}`;
      } catch {
        /* not a problem body */
      }
      throw new ApiError(res.status, detail, problem);
    }
    return res;
  }

  async listRigs() {
    return (await (await this.request('v1/rigs')).json()).data;
  }

  async uploadRig(file) {
    const form = new FormData();
    form.append('file', file, file.name);
    return (await this.request('v1/rigs', { method: 'POST', body: form })).json();
  }

  async rigFile(id) {
    return (await this.request(`v1/rigs/${encodeURIComponent(id)}/file`)).arrayBuffer();
  }

  async retargetJson(body) {
    return (await this.request('v1/retarget', jsonPost(body, 'application/json'))).json();
  }

  async retargetGlb(body) {
    return (await this.request('v1/retarget', jsonPost(body, GLB))).arrayBuffer();
  }
}

function jsonPost(body, accept) {
  return { method: 'POST', body: JSON.stringify(body), headers: { 'Content-Type': 'application/json' }, accept };
}
