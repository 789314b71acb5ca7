-- s2h PostgreSQL schema, version 1. Applied by service.store.pg_migrate under an advisory lock; never edit an
-- applied migration: add NNN_<what>.sql with the next number instead.
CREATE TABLE meta (
    key text PRIMARY KEY,
    value bytea NOT NULL
);

CREATE TABLE rigs (
    seq bigserial UNIQUE,
    tenant text NOT NULL,
    id text NOT NULL,
    name text NOT NULL,
    format text NOT NULL,
    created_at timestamptz NOT NULL DEFAULT now(),
    content_sha256 text NOT NULL,
    size bigint NOT NULL,
    filename text,
    media_type text NOT NULL,
    record text NOT NULL,     -- orjson text, as stored (key order kept, like SQLite)
    etag text NOT NULL,
    original bytea NOT NULL,
    PRIMARY KEY (tenant, id)
);

CREATE TABLE jobs (
    seq bigserial UNIQUE,
    tenant text NOT NULL,
    id text NOT NULL,
    status text NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed')),
    created_at timestamptz NOT NULL DEFAULT now(),
    updated_at timestamptz NOT NULL DEFAULT now(),
    request text NOT NULL,
    error text,
    frames integer,
    result_json bytea,
    result_glb bytea,
    attempts integer NOT NULL DEFAULT 0,
    owner text,               -- the replica (store instance) that holds the lease
    lease_until timestamptz,  -- a running job whose lease expired is claimable again
    PRIMARY KEY (tenant, id)
);
CREATE INDEX jobs_claimable ON jobs (seq) WHERE status IN ('queued', 'running');

CREATE TABLE job_keys (
    tenant text NOT NULL,
    key text NOT NULL,
    request_sha256 text NOT NULL,
    job_id text NOT NULL,
    created_at timestamptz NOT NULL DEFAULT now(),
    PRIMARY KEY (tenant, key)
);
