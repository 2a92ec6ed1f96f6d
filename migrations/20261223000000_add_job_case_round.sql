-- Refinement (issue 19): a job's cases beyond its grid, added round by round. 0 is the grid.
ALTER TABLE job_cases ADD COLUMN round INTEGER NOT NULL DEFAULT 0;
