-- culdesac storage schema, version 2: API keys and who owns what.
--
-- * A key is a credential of a principal, its `name`: keys that share a name
--   share their resources (so a key can be rotated without losing them).
--   Only the SHA-256 of a token is stored; `prefix` (the token's first 12
--   characters, e.g. "cds_AbCdEfGh") identifies it in listings and logs.
-- * Every stored resource records the principal that made it (`owner`) and
--   the key it used (`owner_key`). NULL means "made without a key": rows from
--   before this migration, and rows made while the service ran open.

CREATE TABLE api_keys (
    id          TEXT PRIMARY KEY NOT NULL,
    name        TEXT NOT NULL,
    scope       TEXT NOT NULL CHECK (scope IN ('read', 'write', 'admin')),
    prefix      TEXT NOT NULL,
    hash        TEXT NOT NULL UNIQUE,
    created_at  TEXT NOT NULL,
    revoked_at  TEXT
);
CREATE INDEX api_keys_by_created ON api_keys (created_at, id);

ALTER TABLE jobs ADD COLUMN owner TEXT;
ALTER TABLE jobs ADD COLUMN owner_key TEXT;
ALTER TABLE scenarios ADD COLUMN owner TEXT;
ALTER TABLE scenarios ADD COLUMN owner_key TEXT;
ALTER TABLE controllers ADD COLUMN owner TEXT;
ALTER TABLE controllers ADD COLUMN owner_key TEXT;

-- A key's lists and its quota usage read only its own rows.
CREATE INDEX jobs_by_owner_kind_created ON jobs (owner, kind, created_at, id);
CREATE INDEX scenarios_by_owner_created ON scenarios (owner, created_at, id);
CREATE INDEX controllers_by_owner_created ON controllers (owner, created_at, id);
