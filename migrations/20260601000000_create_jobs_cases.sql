-- The calibration store: jobs, the cases they share (one row per deterministic case id),
-- and the job ↔ case link that carries each case's objectives against that job's data.

CREATE TABLE jobs (
    id                     TEXT PRIMARY KEY NOT NULL,
    created_at             REAL NOT NULL,
    -- The normalised job request (defaults filled in), as JSON.
    spec_json              TEXT NOT NULL,
    -- The measured profile (CSV text) and mass flow rate the cases are ranked against.
    measured_csv           TEXT NOT NULL,
    measured_mass_flow_g_s REAL NOT NULL,
    cancelled              INTEGER NOT NULL DEFAULT 0,
    finished_at            REAL,
    -- The final ranking, written when the last case of the job finishes.
    ranking_json           TEXT
);

CREATE TABLE cases (
    -- SHA-256 of the simulator version and the case's complete spec.
    id               TEXT PRIMARY KEY NOT NULL,
    spec_json        TEXT NOT NULL,
    state            TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done', 'failed')),
    attempts         INTEGER NOT NULL DEFAULT 0,
    max_attempts     INTEGER NOT NULL,
    lease_token      TEXT,
    lease_expires_at REAL,
    worker           TEXT,
    progress         REAL,
    phase            TEXT,
    error_kind       TEXT,
    error            TEXT,
    created_at       REAL NOT NULL,
    started_at       REAL,
    finished_at      REAL,
    -- How many results were accepted for this case (never more than 1).
    completions      INTEGER NOT NULL DEFAULT 0,
    result_json      TEXT,
    profile_csv      TEXT,
    mass_flow_g_s    REAL,
    mass_flow_se_g_s REAL,
    wall_time_s      REAL,
    a0               REAL,
    a1               REAL,
    b0               REAL,
    b1               REAL,
    fit_error        TEXT
);

CREATE INDEX cases_by_state ON cases (state, lease_expires_at);

CREATE TABLE job_cases (
    job_id            TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    case_id           TEXT NOT NULL REFERENCES cases (id),
    ord               INTEGER NOT NULL,
    -- The grid point of this case, e.g. {"mu_g": 0.1, "mu_p": 0.4, "mu_w": 0.4}.
    params_json       TEXT NOT NULL,
    -- Objectives against this job's measured data, each stored on its own.
    mass_flow_rel_err REAL,
    within_tolerance  INTEGER,
    vr_rmse_cm_s      REAL,
    vr_rel_rmse       REAL,
    chi2_per_dof      REAL,
    n_bins            INTEGER,
    r_min_cm          REAL,
    r_max_cm          REAL,
    score             REAL,
    objectives_json   TEXT,
    PRIMARY KEY (job_id, case_id)
);

CREATE INDEX job_cases_by_case ON job_cases (case_id);
