-- Diagnoses of finished jobs (issue 6): what the best case still gets wrong, which missing
-- effect explains it, and the recalibration with that effect. The probe and recalibration
-- cases are ordinary jobs and cases; a diagnosis only remembers which jobs they are.

CREATE TABLE diagnoses (
    id            TEXT PRIMARY KEY NOT NULL,
    job_id        TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    created_at    REAL NOT NULL,
    updated_at    REAL NOT NULL,
    state         TEXT NOT NULL CHECK (state IN ('probing', 'recalibrating', 'done', 'failed')),
    -- The options it was started with (significance level, ṁ error, effects, …), as JSON.
    options_json  TEXT NOT NULL,
    -- The plan: best case, friction neighbours, probe job per effect, as JSON.
    plan_json     TEXT NOT NULL,
    recal_job_id  TEXT,
    -- The answer, when done.
    report_json   TEXT,
    error         TEXT
);

CREATE INDEX diagnoses_by_job ON diagnoses (job_id, created_at);
