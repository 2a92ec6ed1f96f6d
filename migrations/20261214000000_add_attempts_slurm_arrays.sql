-- Where cases ran, and the Slurm job arrays submitted for each job.

-- One row per lease: who ran the attempt and where (host, Slurm job and array index), how it
-- ended. An attempt whose lease was lost (walltime kill, node failure, preemption) keeps
-- `outcome` NULL; readers tell it from the running one by the case's current lease token.
CREATE TABLE case_attempts (
    id                  INTEGER PRIMARY KEY AUTOINCREMENT,
    case_id             TEXT NOT NULL REFERENCES cases (id),
    -- The case's attempt counter when leased (a new job may reset it, so not unique).
    attempt             INTEGER NOT NULL,
    lease_token         TEXT NOT NULL,
    worker              TEXT NOT NULL,
    host                TEXT,
    -- The Slurm job id (of the array, for an array task) and the task's array index.
    slurm_job_id        TEXT,
    slurm_array_task_id INTEGER,
    started_at          REAL NOT NULL,
    last_seen_at        REAL NOT NULL,
    ended_at            REAL,
    -- done, failed or requeued (as the result was taken); NULL while running or once lost.
    outcome             TEXT
);

CREATE INDEX case_attempts_by_case ON case_attempts (case_id, id);
CREATE UNIQUE INDEX case_attempts_by_token ON case_attempts (lease_token);

-- The job arrays of workers the Slurm launcher submitted. No foreign key on the job: a
-- deleted job's arrays stay here until the launcher has cancelled them.
CREATE TABLE slurm_arrays (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id       TEXT NOT NULL,
    slurm_job_id TEXT NOT NULL,
    tasks        INTEGER NOT NULL,
    submitted_at REAL NOT NULL,
    -- active (tasks may be pending or running), ended (none left in the queue), cancelled.
    state        TEXT NOT NULL CHECK (state IN ('active', 'ended', 'cancelled')),
    ended_at     REAL,
    -- Tasks pending or running in squeue at the launcher's last check, and when that was.
    live_tasks   INTEGER,
    checked_at   REAL
);

CREATE INDEX slurm_arrays_by_job ON slurm_arrays (job_id, id);
CREATE INDEX slurm_arrays_by_state ON slurm_arrays (state);
