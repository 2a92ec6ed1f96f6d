-- Why housekeeping last failed to refresh a job (its measured field unreadable, …): shown on
-- the job, cleared once a refresh succeeds. One bad job no longer stops the others.
ALTER TABLE jobs ADD COLUMN error TEXT;

-- `attempts` counts leases. Those that ended without a result do not spend the case's
-- attempts — infrastructure loss is not the case's fault: `leases_lost` expired (worker
-- killed, node lost, API away past the grace period), `leases_released` were handed back by
-- their worker (SIGTERM, preemption). A case that loses LOST_LEASES_PER_ATTEMPT ×
-- max_attempts leases (one that kills every worker it runs on) fails as lease_expired.
ALTER TABLE cases ADD COLUMN leases_lost INTEGER NOT NULL DEFAULT 0;
ALTER TABLE cases ADD COLUMN leases_released INTEGER NOT NULL DEFAULT 0;

-- One row, rewritten by every /healthz: a real write, so a full disk or a read-only database
-- shows in the health check before a job or a result is refused for it.
CREATE TABLE health (
    id         INTEGER PRIMARY KEY CHECK (id = 1),
    checked_at REAL NOT NULL
);
