-- culdesac storage schema, version 4: the commands of an episode that ran
-- as a session (an external controller over /v1/sessions), so a stored
-- session can be re-run (GET /v1/episodes/{id}/commands, src/sessions.rs).
--
-- * `commands` is the zstd frame of the little-endian IEEE bits of each
--   command's (v, omega), in order: exact, so a replay is byte for byte.
-- * Written once, in the transaction that stores the session's episode;
--   goes with the episode (ON DELETE CASCADE).

CREATE TABLE session_commands (
    job_id         TEXT PRIMARY KEY NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    command_count  INTEGER NOT NULL CHECK (command_count >= 0),
    commands       BLOB NOT NULL
);
