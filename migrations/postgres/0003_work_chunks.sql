-- culdesac storage schema for PostgreSQL, version 3 (the same as
-- migrations/sqlite/0003; this backend has no version 2, which 0001 holds):
-- work chunks, the claimable pieces of one job's round of work (a tuning generation's fitness evaluations, a
-- comparison's cells), so that workers in every process evaluate one job
-- together (src/store/chunks.rs, src/jobs/chunks.rs).
--
-- * The job's owner (the coordinator: the worker holding the job's lease)
--   writes a round's chunks; any worker claims a `pending` one (its own
--   lease: a token and an expiry, as jobs have), heartbeats it and stores
--   its `result` guarded by that token; the reaper puts a chunk whose lease
--   ran out back to `pending`.
-- * `input` is everything needed to evaluate the chunk beside the job's
--   payload (the genomes, or the cells); a coordinator that re-publishes a
--   round (after taking over a job) keeps a chunk whose input is the same
--   text, done or not, and resets one whose input differs.
-- * `done_by` names the worker that stored the result.
-- * A round's chunks are deleted in the transaction that stores the round's
--   outcome; a job's chunks go with the job (ON DELETE CASCADE).

CREATE TABLE work_chunks (
    job_id            TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    round             BIGINT NOT NULL CHECK (round >= 0),
    chunk_index       BIGINT NOT NULL CHECK (chunk_index >= 0),
    input             TEXT NOT NULL CHECK (input::jsonb IS NOT NULL),
    status            TEXT NOT NULL DEFAULT 'pending'
                      CHECK (status IN ('pending', 'running', 'done')),
    lease_token       TEXT,
    lease_owner       TEXT,
    lease_expires_at  TEXT,
    attempts          BIGINT NOT NULL DEFAULT 0 CHECK (attempts >= 0),
    result            TEXT CHECK (result IS NULL OR result::jsonb IS NOT NULL),
    done_by           TEXT,
    created_at        TEXT NOT NULL,
    updated_at        TEXT NOT NULL,
    PRIMARY KEY (job_id, round, chunk_index),
    CHECK ((status = 'running') = (lease_token IS NOT NULL AND lease_expires_at IS NOT NULL)),
    CHECK ((status = 'done') = (result IS NOT NULL))
);
CREATE INDEX work_chunks_claim ON work_chunks (status, created_at);
CREATE INDEX work_chunks_lease ON work_chunks (status, lease_expires_at);
