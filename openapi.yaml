openapi: 3.1.0
info:
  title: hopper-calib calibration service
  version: 0.1.0
  description: |
    Calibrates friction parameters of a DEM model of a quasi-2D wedge hopper against a
    measured velocity field. Jobs fan out to cases (one per grid point, with a deterministic
    id); workers lease cases, run the DEM and post results; cases are ranked against the
    measured data. Errors are JSON: {"error": KIND, "field": PATH|null, "reason": TEXT}.
    With tokens configured, user routes need `Authorization: Bearer USER_TOKEN` and worker
    routes the worker (or user) token; a worker token cannot use user routes.
    Every request with a body must be `application/json` (else 415, field `content-type`);
    a state-changing request from another site (`Origin`, `Sec-Fetch-Site`) is 403
    `cross_origin`; a server bound to loopback answers 421 `bad_host` to a non-loopback
    `Host`. A database that cannot be written (disk full, read-only) is 503
    `storage_unavailable`.
servers:
  - url: http://127.0.0.1:8080
security:
  - user: []
paths:
  /healthz:
    get:
      summary: Liveness and database check
      security: []
      responses:
        "200":
          description: OK
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: {type: string}
                  simulator_version: {type: string}
        "503":
          description: >-
            The database cannot be written (disk full, read-only): error
            `storage_unavailable`
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
        "421": {$ref: "#/components/responses/Error"}
  /metrics:
    get:
      summary: Prometheus text metrics (cases per state, jobs, requests, leases, results)
      security: []
      responses:
        "200":
          description: Prometheus exposition format
          content:
            text/plain:
              schema: {type: string}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/datasets:
    get:
      summary: Bundled measured datasets, with their provenance
      responses:
        "200":
          description: Datasets
          content:
            application/json:
              schema:
                type: object
                properties:
                  datasets:
                    type: array
                    items:
                      type: object
                      properties:
                        id: {type: string}
                        mass_flow_g_s: {type: number}
                        provenance: {type: string}
        "401": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/jobs:
    post:
      summary: Create a job
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/JobRequest"}
            example:
              preset: smoke
              grid: {mu_g: [0.10, 0.20], mu_p: [0.4], mu_w: [0.4]}
              measured: {dataset: gs15-d25-smooth, mass_flow_g_s: 229}
      responses:
        "201":
          description: Created
          content:
            application/json:
              schema:
                allOf:
                  - $ref: "#/components/schemas/Job"
                  - type: object
                    properties:
                      cases: {type: integer, description: cases in the grid}
                      reused: {type: integer, description: cases already stored (never run twice)}
          links:
            # What a new job's id opens. Not GET …/diagnosis: a job has none until one is
            # started (404 until then), so it is reached through StartDiagnosis.
            GetJob:
              operationRef: "#/paths/~1v1~1jobs~1{id}/get"
              parameters: {id: "$response.body#/id"}
            ListCases:
              operationRef: "#/paths/~1v1~1jobs~1{id}~1cases/get"
              parameters: {id: "$response.body#/id"}
            GetRanking:
              operationRef: "#/paths/~1v1~1jobs~1{id}~1ranking/get"
              parameters: {id: "$response.body#/id"}
            GetReport:
              operationRef: "#/paths/~1v1~1jobs~1{id}~1report/get"
              parameters: {id: "$response.body#/id"}
            GetFigure:
              operationRef: "#/paths/~1v1~1jobs~1{id}~1figures~1{figure}/get"
              parameters: {id: "$response.body#/id"}
            StartDiagnosis:
              operationRef: "#/paths/~1v1~1jobs~1{id}~1diagnosis/post"
              parameters: {id: "$response.body#/id"}
            CancelJob:
              operationRef: "#/paths/~1v1~1jobs~1{id}~1cancel/post"
              parameters: {id: "$response.body#/id"}
            DeleteJob:
              operationRef: "#/paths/~1v1~1jobs~1{id}/delete"
              parameters: {id: "$response.body#/id"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "413": {$ref: "#/components/responses/Error"}
        "422": {$ref: "#/components/responses/Error"}
        "415": {$ref: "#/components/responses/Error"}
        "429": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
    get:
      summary: List jobs, newest first, a page at a time (counts and progress aggregated in SQL)
      parameters:
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 1000, default: 100}}
        - {name: offset, in: query, schema: {type: integer, minimum: 0, maximum: 9007199254740991, default: 0}}
      responses:
        "200":
          description: Jobs
          content:
            application/json:
              schema:
                type: object
                properties:
                  jobs:
                    type: array
                    items: {$ref: "#/components/schemas/Job"}
                  total: {type: integer, description: jobs in the store}
                  limit: {type: integer}
                  offset: {type: integer}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/jobs/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: A job's state, counts per case state, progress and ETA
      responses:
        "200":
          description: The job
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
    delete:
      summary: Delete a job (its finished cases stay stored for reuse)
      responses:
        "204": {description: Deleted}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "415": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/jobs/{id}/cancel:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    post:
      summary: Cancel a job; its unfinished cases are no longer leased (unless another job shares them)
      responses:
        "200":
          description: The cancelled job
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "415": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/jobs/{id}/cases:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: The job's cases with their results and objectives, a page at a time
      parameters:
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 1000, default: 100}}
        - {name: offset, in: query, schema: {type: integer, minimum: 0, maximum: 9007199254740991, default: 0}}
      responses:
        "200":
          description: Cases in grid order
          content:
            application/json:
              schema:
                type: object
                properties:
                  job_id: {type: string}
                  cases:
                    type: array
                    items: {$ref: "#/components/schemas/JobCase"}
                  total: {type: integer, description: cases of the job}
                  limit: {type: integer}
                  offset: {type: integer}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/jobs/{id}/cases.csv:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: Every case of the job as one CSV table for pandas (issue 20), in grid order
      description: |
        One row per case (any state), a header line, empty cells for nulls. The columns:
        case_id, ord, round, refined, rank, state, attempts, max_attempts, wall_time_s; then
        every parameter of the case spec (the job's grid axes first, nested keys joined by
        "."); then mass_flow_g_s, mass_flow_se_g_s, a0_cm2_s, a0_se_cm2_s, a1_cm_s,
        a1_se_cm_s, b0, b0_se, b1_per_cm, b1_se_per_cm, r2_eq42, r2_eq43, fit_error (the
        paper's eqs 4.2–4.3, fitted over the preset's resolved r range), the job's objectives
        (mass_flow_rel_err, within_tolerance, vr_rmse_cm_s, vr_rel_rmse, chi2_per_dof,
        chi2_per_dof_se, n_bins, r_min_cm, r_max_cm, score, steady, reentry_blocked,
        field_error), error_kind, error, started_at_s, finished_at_s (Unix time). Integers
        have no decimal point, floats always have one or an exponent, booleans are
        true/false. `hopper export cases JOB --parquet FILE` writes the same table as Parquet.
      responses:
        "200":
          description: CSV (served as an attachment named JOB-cases.csv)
          content:
            text/csv:
              schema: {type: string}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/jobs/{id}/ranking:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: The ranking, best first (stored when the job finishes, partial while it runs)
      parameters:
        - {name: limit, in: query, description: only the first entries, schema: {type: integer, minimum: 0, maximum: 1000000}}
      responses:
        "200":
          description: Ranking
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Ranking"}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/jobs/{id}/posterior:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: The posterior over the job's parameters, through Gaussian-process surrogates of its objectives
      description: >
        Surrogates of the relative ṁ error and of ln χ²/dof over the box the grid spans (each
        case's own SEs as observation noise); a uniform prior on the box; the measured ṁ with
        relative SD refine.mass_flow_rel_sd (default half the tolerance) and the field's χ²
        scaled by the Birge ratio; sampled by an affine-invariant ensemble. Works for any job
        with three or more cases with results (partial while it runs).
      responses:
        "200":
          description: Posterior
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Posterior"}
        "404": {$ref: "#/components/responses/Error"}
        "409": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/jobs/{id}/diagnosis:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    post:
      summary: Start a diagnosis of a finished job (residual → missing effect → recalibration)
      description: >
        Probe runs switch each candidate effect on around the best case; the residual is
        regressed on their signatures beside the grid's friction directions; a significant
        effect is added and the grid recalibrated with its parameter as a new axis. Probe and
        recalibration cases are ordinary jobs (see probe_jobs, recalibration_job_id).
      requestBody:
        required: false
        content:
          application/json:
            schema: {$ref: "#/components/schemas/DiagnosisOptions"}
      responses:
        "202":
          description: Started
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Diagnosis"}
        "404": {$ref: "#/components/responses/Error"}
        "409": {$ref: "#/components/responses/Error"}
        "422": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "413": {$ref: "#/components/responses/Error"}
        "415": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
    get:
      summary: The newest diagnosis of a job; the answer once state is done
      responses:
        "200":
          description: Diagnosis
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Diagnosis"}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/cases/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string, description: SHA-256 of the simulator version and the spec}}
    get:
      summary: One case, its spec and full run result
      parameters:
        - {name: view, in: query, description: "summary: the result without its bins, maps and ṁ series", schema: {type: string, enum: [summary]}}
      responses:
        "200":
          description: The case
          content:
            application/json:
              schema:
                type: object
                properties:
                  case_id: {type: string}
                  state: {$ref: "#/components/schemas/StoredCaseState"}
                  attempts: {type: integer}
                  max_attempts: {type: integer}
                  completions: {type: integer}
                  spec: {type: object, description: hopper CaseSpec}
                  mass_flow_g_s: {type: [number, "null"]}
                  a0: {type: [number, "null"]}
                  a1: {type: [number, "null"]}
                  b0: {type: [number, "null"]}
                  b1: {type: [number, "null"]}
                  fit_error: {type: [string, "null"]}
                  error_kind: {type: [string, "null"]}
                  error: {type: [string, "null"]}
                  result: {type: [object, "null"], description: hopper RunResult}
                  host: {type: [string, "null"], description: where the attempt whose result was taken ran (else the latest)}
                  slurm_job_id: {type: [string, "null"]}
                  slurm_array_task_id: {type: [integer, "null"]}
                  runs:
                    type: array
                    items: {$ref: "#/components/schemas/Run"}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/cases/{id}/profile:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: The case's front-layer profile CSV (the measured-profile format plus extra columns)
      responses:
        "200":
          description: CSV
          content:
            text/csv:
              schema: {type: string}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/jobs/{id}/figures/{figure}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
      - name: figure
        in: path
        required: true
        description: |
          mass-flow.svg (ṁ against μw per (μg, μp), measured ṁ and tolerance band; paper fig 22),
          vr-theta.svg (v_r against θ at several r, measured and best case; fig 23),
          vr-x2.svg (v_r against (θ/θw)² with the eq 4.1 fits; fig 24a),
          vr0-r.svg (v_r0 against 1/r, eq 4.2; figs 9b, 24b), f-r.svg (F against r, eq 4.3;
          figs 9c, 24c), residual.svg (measured − best case v_r over (r, θ)), posterior.svg (the
          posterior's corner plot with the grid and refined cases), surrogate.svg (the
          surrogates over each pair of axes), convergence.svg (best objective against cases run).
        schema: {type: string, enum: [mass-flow.svg, vr-theta.svg, vr-x2.svg, vr0-r.svg, f-r.svg, residual.svg, posterior.svg, surrogate.svg, convergence.svg]}
      - {name: case, in: query, description: draw this case of the job instead of the best-ranked one, schema: {type: string}}
    get:
      summary: A job figure drawn on the server from the stored results
      description: |
        SVG with a <metadata id="hopper-figure"> element: JSON with the figure key and, per
        series, its label, mark (circles, triangles, line, cells, band), colour and point count.
      responses:
        "200":
          description: SVG
          content:
            image/svg+xml:
              schema: {type: string}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/jobs/{id}/report:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: The job's self-contained HTML report (figures inline as SVG, ranking, a0…b1 per case)
      responses:
        "200":
          description: HTML
          content:
            text/html:
              schema: {type: string}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/cases/{id}/figures/{figure}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
      - name: figure
        in: path
        required: true
        description: vy.svg, vx.svg, phi.svg (wall-layer maps; paper figs 6–8), mass-flow-t.svg (ṁ(t) with the measuring window)
        schema: {type: string, enum: [vy.svg, vx.svg, phi.svg, mass-flow-t.svg]}
      - {name: job, in: query, description: also draw this job's measured ṁ on ṁ(t), schema: {type: string}}
    get:
      summary: A figure of one finished case, drawn on the server
      responses:
        "200":
          description: SVG (with the same metadata as the job figures)
          content:
            image/svg+xml:
              schema: {type: string}
        "404": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /:
    get:
      summary: The dashboard (job list); the page reads the API with the user's token
      security: []
      responses:
        "200":
          description: HTML
          content:
            text/html:
              schema: {type: string}
        "421": {$ref: "#/components/responses/Error"}
  /jobs/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: The dashboard's job page (progress, ranking, figures; polls the API)
      security: []
      responses:
        "200":
          description: HTML
          content:
            text/html:
              schema: {type: string}
        "421": {$ref: "#/components/responses/Error"}
  /cases/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    get:
      summary: The dashboard's case page (maps, ṁ(t))
      security: []
      responses:
        "200":
          description: HTML
          content:
            text/html:
              schema: {type: string}
        "421": {$ref: "#/components/responses/Error"}
  /assets/dashboard.js:
    get:
      summary: The dashboard's script
      security: []
      responses:
        "200":
          description: JavaScript
          content:
            text/javascript:
              schema: {type: string}
        "421": {$ref: "#/components/responses/Error"}
  /assets/dashboard.css:
    get:
      summary: The dashboard's stylesheet
      security: []
      responses:
        "200":
          description: CSS
          content:
            text/css:
              schema: {type: string}
        "421": {$ref: "#/components/responses/Error"}
  /v1/worker/lease:
    post:
      summary: Lease the next queued case
      security:
        - worker: []
        - user: []
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [worker]
              properties:
                worker: {type: string, minLength: 1, maxLength: 128, pattern: '^[^\x00-\x1f\x7f-\x9f]*$', description: no control characters}
                job_id: {type: [string, "null"], maxLength: 128, pattern: '^[^\x00-\x1f\x7f-\x9f]*$', description: lease only this job's cases (the Slurm launcher's workers serve one job each)}
                time_left_s:
                  type: [number, "null"]
                  description: >-
                    seconds of walltime the worker has left; cases of a job whose longest
                    finished case took longer are not leased
                placement: {$ref: "#/components/schemas/OptionalPlacement"}
                simulator_version:
                  type: [string, "null"]
                  description: >-
                    the worker's simulator version; an API of another version answers 409
                    simulator_mismatch (a case id names its simulator version)
      responses:
        "200":
          description: A lease
          content:
            application/json:
              schema:
                type: object
                properties:
                  case_id: {type: string}
                  lease_token: {type: string}
                  spec: {type: object}
                  attempt: {type: integer}
                  lease_secs: {type: number}
                  heartbeat_secs: {type: number}
        "204":
          description: Nothing queued for this worker
          headers:
            hopper-expected-case-secs:
              description: >-
                queued cases exist but none fits the worker's time_left_s: the longest
                finished case of the job, in seconds (the worker stops)
              schema: {type: number}
            hopper-job-finished:
              description: the worker's job_id has nothing queued or running (done, cancelled or deleted; the worker exits)
              schema: {type: string, enum: ["true"]}
        "401": {$ref: "#/components/responses/Error"}
        "409": {$ref: "#/components/responses/Error"}
        "413": {$ref: "#/components/responses/Error"}
        "415": {$ref: "#/components/responses/Error"}
        "422": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/worker/cases/{id}/heartbeat:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    post:
      summary: Renew a lease and report progress
      security:
        - worker: []
        - user: []
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [lease_token]
              properties:
                lease_token: {type: string, minLength: 1, maxLength: 128, pattern: '^[^\x00-\x1f\x7f-\x9f]*$'}
                progress: {type: [number, "null"], minimum: 0, maximum: 1}
                phase: {type: [string, "null"], enum: [filling, warmup, measuring, null]}
                placement: {$ref: "#/components/schemas/OptionalPlacement"}
      responses:
        "200":
          description: Outcome
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: {type: string, enum: [renewed, lost, cancelled]}
        "401": {$ref: "#/components/responses/Error"}
        "413": {$ref: "#/components/responses/Error"}
        "415": {$ref: "#/components/responses/Error"}
        "422": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "404": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/worker/cases/{id}/release:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    post:
      summary: Hand a live lease back unfinished
      security:
        - worker: []
        - user: []
      description: >-
        What a worker does on SIGTERM (preemption, scancel, shutdown): the case is queued
        again at once and the attempt spends none of the case's max_attempts. Only the live
        lease can be released; any other token is `not_held` and changes nothing.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [lease_token]
              properties:
                lease_token: {type: string, minLength: 1, maxLength: 128, pattern: '^[^\x00-\x1f\x7f-\x9f]*$'}
      responses:
        "200":
          description: Outcome
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: {type: string, enum: [released, not_held]}
        "401": {$ref: "#/components/responses/Error"}
        "404": {$ref: "#/components/responses/Error"}
        "413": {$ref: "#/components/responses/Error"}
        "415": {$ref: "#/components/responses/Error"}
        "422": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
  /v1/worker/cases/{id}/result:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string}}
    post:
      summary: Post a case's result (accepted once per case id; later ones are duplicates)
      security:
        - worker: []
        - user: []
      description: >-
        The lease token must be one of this case's attempts: the live lease, or one that
        expired without a result (a late `done` is accepted while the case has no result,
        even after its attempts were spent; a late failure is `stale` and changes nothing).
        Any other token gets 409 and changes nothing.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              oneOf:
                - $ref: "#/components/schemas/DoneResult"
                - $ref: "#/components/schemas/FailedResult"
      responses:
        "200":
          description: Outcome
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: {type: string, enum: [accepted, requeued, duplicate, stale]}
        "404": {$ref: "#/components/responses/Error"}
        "409": {$ref: "#/components/responses/Error"}
        "413": {$ref: "#/components/responses/Error"}
        "415": {$ref: "#/components/responses/Error"}
        "422": {$ref: "#/components/responses/Error"}
        "400": {$ref: "#/components/responses/Error"}
        "401": {$ref: "#/components/responses/Error"}
        "403": {$ref: "#/components/responses/Error"}
        "421": {$ref: "#/components/responses/Error"}
        "503": {$ref: "#/components/responses/Error"}
components:
  securitySchemes:
    user:
      type: http
      scheme: bearer
      description: The user token (`hopper serve --user-token`, `HOPPER_USER_TOKEN`).
    worker:
      type: http
      scheme: bearer
      description: The worker token (`hopper serve --worker-token`, `HOPPER_WORKER_TOKEN`).
  responses:
    Error:
      description: An error naming the field and the reason
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
  schemas:
    Error:
      type: object
      required: [error, reason]
      properties:
        error: {type: string, description: "malformed_json, invalid_request, body_too_large, unsupported_media_type, unauthorized, forbidden, cross_origin, bad_host, not_found, no_route, conflict, lease_mismatch, simulator_mismatch, storage_unavailable, internal, …"}
        field: {type: [string, "null"], description: "dotted path into the request, e.g. grid.mu_g, measured.profile_csv, body"}
        reason: {type: string}
    JobRequest:
      type: object
      additionalProperties: false
      description: Every field is optional; the empty job is the paper's 27 cases at the standard preset on the bundled data.
      properties:
        name: {type: [string, "null"]}
        preset: {type: [string, "null"], enum: [smoke, quick, standard, paper, null], default: standard}
        system:
          type: object
          additionalProperties: false
          properties:
            d_mean_mm: {type: [number, "null"]}
            d_sd_mm: {type: [number, "null"]}
            rho_kg_m3: {type: [number, "null"]}
            theta_w_deg: {type: [number, "null"]}
            b_cm: {type: [number, "null"]}
            d0_cm: {type: [number, "null"]}
            height_cm: {type: [number, "null"]}
            front_back_walls: {type: [boolean, "null"]}
            grit: {type: [integer, "null"], minimum: 0, maximum: 4294967295}
        overrides:
          type: object
          description: Any case-spec parameter by its paper name (mu_r, e, warmup_s, measure_s, …).
          additionalProperties: true
        grid:
          type: [object, "null"]
          description: Values per parameter; the cases are the Cartesian product (default mu_g × mu_p × mu_w of the paper).
          additionalProperties:
            type: array
            minItems: 1
        measured:
          type: object
          additionalProperties: false
          properties:
            dataset: {type: [string, "null"], enum: [gs15-d25-smooth, null]}
            profile_csv: {type: [string, "null"], description: "polar r_cm,theta_deg,vr_cm_s[,vr_se_cm_s,vtheta_cm_s,vtheta_se_cm_s,dr_cm,dtheta_deg] on any grid, or Cartesian x_cm,y_cm,vx_cm_s,vy_cm_s[,vx_se_cm_s,vy_se_cm_s] (origin at the orifice centre, y up)"}
            mass_flow_g_s: {type: [number, "null"], exclusiveMinimum: 0}
        seed: {type: [integer, "null"], minimum: 0, maximum: 18446744073709551615}
        ranking:
          type: object
          additionalProperties: false
          properties:
            mass_flow_tolerance: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.05}
            metric: {type: string, enum: [rmse, chi2, score], default: rmse}
            r_min_cm: {type: [number, "null"], exclusiveMinimum: 0}
            r_max_cm: {type: [number, "null"], exclusiveMinimum: 0, description: must exceed r_min_cm}
            field_tolerance: {type: number, exclusiveMinimum: 0, default: 0.05}
        max_attempts: {type: [integer, "null"], minimum: 1, maximum: 20, default: 3}
        warm_start:
          type: [boolean, "null"]
          default: true
          description: >-
            Start every case from the flowing state of the grid's centre (its middle value on
            each friction axis) instead of the bed at rest; each case then warms up until its
            own mass flow is steady (at least 0.15 s, 0.1 s for smoke, at most warmup_s). The
            case spec's warm_start key (source friction, discharge_s, min_warmup_s) records it
            and is part of the case id. Ignored when overrides give a warm_start.
        adaptive:
          type: [boolean, "null"]
          default: true
          description: >-
            Measure each case until the relative standard error of its mass flow is at most
            0.5 % and that of its front-layer field over the preset's resolved range at most
            0.8 % (checked at the end of each tenth of measure_s, from half of it on), at most
            measure_s. The case spec's measure_targets key (mass_flow_rel_se, field_rel_se,
            min_measure_s) records it; a result's measurement object reports the time measured
            and the standard errors reached. Ignored when overrides give measure_targets.
        refine:
          description: >-
            After the grid, propose and run new cases between its points (every axis of two or
            more numbers whose parameter takes a fraction spans the box; other axes are held at
            the best case's value), in rounds of `batch` cases, until `budget` cases or
            convergence. The rule follows the paper's two stages: while no case meets the ṁ
            tolerance, the probability of meeting it; then the expected improvement of
            ln χ²/dof times that probability, a batch by the kriging believer. Refined cases
            are ordinary cases, ranked with the grid's and marked `refined` with their `round`.
          oneOf:
            - type: "null"
            - type: object
              additionalProperties: false
              properties:
                budget: {type: integer, minimum: 0, maximum: 200, default: 0, description: most cases refinement adds}
                batch: {type: [integer, "null"], minimum: 1, maximum: 64, description: cases per round (default the server's free workers)}
                min_improvement: {type: number, exclusiveMinimum: 0, default: 0.01, description: converged when the best expected improvement of ln χ²/dof falls below this}
                min_distance: {type: number, minimum: 0, maximum: 0.5, default: 0.05, description: no new case closer than this to another, in box widths}
                mass_flow_rel_sd: {type: [number, "null"], exclusiveMinimum: 0, exclusiveMaximum: 1, description: relative SD of the measured ṁ in the posterior (default half the ranking tolerance)}
    Posterior:
      type: object
      required: [parameters, posterior, cases, convergence, surrogates]
      properties:
        parameters: {type: array, items: {type: string}, description: the axes of the box, in order}
        held: {type: array, items: {type: string}, description: grid axes not refined (discrete or single-valued)}
        posterior:
          type: object
          properties:
            marginals:
              type: array
              items:
                type: object
                properties:
                  name: {type: string}
                  mean: {type: number}
                  sd: {type: number}
                  median: {type: number}
                  ci68: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
                  ci95: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
                  prior: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
            correlation: {type: array, items: {type: array, items: {type: number}}}
            directions:
              type: array
              description: principal directions on the unit box, least pinned first
              items:
                type: object
                properties:
                  vector: {type: array, items: {type: number}}
                  label: {type: string}
                  sd_ratio: {type: number, description: posterior SD along it over the prior's}
                  verdict: {type: string, enum: [pinned, weakly pinned, not pinned]}
            map: {type: array, items: {type: number}}
            log_density_95: {type: number}
            acceptance: {type: number}
            n_samples: {type: integer}
            samples: {type: array, items: {type: array, items: {type: number}}}
            likelihood: {type: object}
        cases:
          type: array
          items:
            type: object
            properties:
              case_id: {type: string}
              params: {type: object}
              refined: {type: boolean}
              round: {type: integer}
              within_tolerance: {type: [boolean, "null"]}
              chi2_per_dof: {type: [number, "null"]}
              inside_95: {type: boolean}
        grid_cases_inside_95: {type: integer}
        refined_cases: {type: integer}
        best: {oneOf: [{type: "null"}, {$ref: "#/components/schemas/RankEntry"}]}
        surrogates: {type: object}
        convergence:
          type: array
          items:
            type: object
            properties:
              cases: {type: integer}
              best_chi2_per_dof: {type: [number, "null"]}
              best_mass_flow_rel_err: {type: number}
        maps:
          type: array
          description: the surrogates over each pair of axes (x, y index parameters), the others at the MAP
          items:
            type: object
            properties:
              x: {type: integer}
              y: {type: integer}
              xs: {type: array, items: {type: number}}
              ys: {type: array, items: {type: number}}
              chi2_per_dof: {type: [array, "null"], items: {type: array, items: {type: number}}}
              p_within_tolerance: {type: array, items: {type: array, items: {type: number}}}
        method: {type: string}
    CaseState:
      type: string
      enum: [queued, running, done, failed, cancelled]
    StoredCaseState:
      type: string
      enum: [queued, running, done, failed]
    Job:
      type: object
      properties:
        id: {type: string}
        name: {type: [string, "null"]}
        state: {type: string, enum: [queued, running, done, failed, cancelled]}
        created_at: {type: number, description: seconds since the epoch}
        finished_at: {type: [number, "null"]}
        counts:
          type: object
          properties:
            queued: {type: integer}
            running: {type: integer}
            done: {type: integer}
            failed: {type: integer}
            cancelled: {type: integer}
        total: {type: integer}
        progress: {type: number}
        eta_s: {type: [number, "null"]}
        preset: {type: string}
        request: {$ref: "#/components/schemas/JobRequest"}
        error:
          type: string
          description: >-
            why housekeeping could not refresh the job last time (its objectives or ranking
            are missing meanwhile); absent once a refresh succeeds
        slurm_arrays:
          type: array
          description: the Slurm job arrays submitted for the job (GET /v1/jobs/{id}; absent when none)
          items: {$ref: "#/components/schemas/SlurmArray"}
    SlurmArray:
      type: object
      properties:
        job_id: {type: string}
        slurm_job_id: {type: string}
        tasks: {type: integer}
        submitted_at: {type: number}
        state: {type: string, enum: [active, ended, cancelled]}
        ended_at: {type: [number, "null"]}
        live_tasks: {type: [integer, "null"], description: tasks pending or running at the launcher's last check}
        checked_at: {type: [number, "null"]}
    Placement:
      type: object
      additionalProperties: false
      description: where a worker runs
      properties:
        host: {type: [string, "null"], maxLength: 128, pattern: '^[^\x00-\x1f\x7f-\x9f]*$'}
        slurm_job_id: {type: [string, "null"], maxLength: 128, pattern: '^[^\x00-\x1f\x7f-\x9f]*$', description: "SLURM_ARRAY_JOB_ID for an array task, else SLURM_JOB_ID"}
        slurm_array_task_id: {type: [integer, "null"], minimum: 0, maximum: 9223372036854775807}
    Run:
      type: object
      description: one attempt at a case (one lease)
      properties:
        case_id: {type: string}
        attempt: {type: integer}
        worker: {type: string}
        host: {type: [string, "null"]}
        slurm_job_id: {type: [string, "null"]}
        slurm_array_task_id: {type: [integer, "null"]}
        started_at: {type: number}
        last_seen_at: {type: number}
        ended_at: {type: [number, "null"]}
        outcome:
          type: string
          enum: [running, done, failed, requeued, duplicate, stale, lost]
          description: lost = the lease expired or was given up without a result (killed, node failure, preemption)
    Objectives:
      type: object
      properties:
        mass_flow_g_s: {type: number}
        measured_mass_flow_g_s: {type: number}
        mass_flow_rel_err: {type: number}
        within_tolerance: {type: boolean}
        r_range_cm: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
        n_bins: {type: [integer, "null"], description: "measured bins compared (the model evaluated on them: as is, re-binned or interpolated)"}
        n_bins_outside_range: {type: [integer, "null"], description: measured bins outside the compared r range (the preset's resolved range)}
        n_bins_outside_model: {type: [integer, "null"], description: measured bins in range that the model's field does not reach}
        n_bins_interpolated: {type: [integer, "null"], description: compared bins whose model value was interpolated (its error added to σ)}
        vr_rmse_cm_s: {type: [number, "null"]}
        vr_rel_rmse: {type: [number, "null"]}
        chi2_per_dof: {type: [number, "null"]}
        score: {type: [number, "null"]}
        field_error: {type: string}
        steady: {type: [boolean, "null"], description: the run's mass flow passed the steadiness tests}
        reentry_blocked: {type: [boolean, "null"], description: "the free surface reached the height where recycled beads re-enter, or the flow oscillated"}
    JobCase:
      type: object
      properties:
        case_id: {type: string}
        ord: {type: integer}
        params: {type: object}
        state: {$ref: "#/components/schemas/CaseState"}
        attempts: {type: integer}
        max_attempts: {type: integer}
        progress: {type: [number, "null"]}
        phase: {type: [string, "null"]}
        worker: {type: [string, "null"]}
        started_at: {type: [number, "null"]}
        finished_at: {type: [number, "null"]}
        completions: {type: integer}
        mass_flow_g_s: {type: [number, "null"]}
        mass_flow_se_g_s: {type: [number, "null"]}
        wall_time_s: {type: [number, "null"]}
        a0: {type: [number, "null"]}
        a1: {type: [number, "null"]}
        b0: {type: [number, "null"]}
        b1: {type: [number, "null"]}
        fit_error: {type: [string, "null"]}
        objectives:
          oneOf:
            - $ref: "#/components/schemas/Objectives"
            - type: "null"
        error_kind: {type: [string, "null"]}
        error: {type: [string, "null"]}
        host: {type: [string, "null"], description: where the attempt whose result was taken ran (else the latest)}
        slurm_job_id: {type: [string, "null"]}
        slurm_array_task_id: {type: [integer, "null"]}
        runs:
          type: array
          items: {$ref: "#/components/schemas/Run"}
    RankEntry:
      type: object
      properties:
        rank: {type: [integer, "null"], description: 1 = best; null for cases without a result}
        case_id: {type: string}
        state: {$ref: "#/components/schemas/CaseState"}
        mu_g: {type: number}
        mu_p: {type: number}
        mu_w: {type: number}
        params: {type: object}
        refined: {type: boolean, description: added by refinement}
        round: {type: integer, description: 0 for the grid, k for the k-th refinement round}
        mass_flow_g_s: {type: [number, "null"]}
        mass_flow_rel_err: {type: [number, "null"]}
        within_tolerance: {type: [boolean, "null"]}
        a0: {type: [number, "null"]}
        a1: {type: [number, "null"]}
        b0: {type: [number, "null"]}
        b1: {type: [number, "null"]}
        vr_rmse_cm_s: {type: [number, "null"]}
        vr_rel_rmse: {type: [number, "null"]}
        chi2_per_dof: {type: [number, "null"]}
        n_bins: {type: [integer, "null"], description: "measured bins compared (the model evaluated on them: as is, re-binned or interpolated)"}
        n_bins_outside_range: {type: [integer, "null"], description: measured bins outside the compared r range (the preset's resolved range)}
        n_bins_outside_model: {type: [integer, "null"], description: measured bins in range that the model's field does not reach}
        n_bins_interpolated: {type: [integer, "null"], description: compared bins whose model value was interpolated (its error added to σ)}
        score: {type: [number, "null"]}
        steady: {type: [boolean, "null"]}
        reentry_blocked: {type: [boolean, "null"]}
        fit_error: {type: string}
        field_error: {type: string}
        error_kind: {type: string}
        error: {type: string}
    DoneResult:
      type: object
      additionalProperties: false
      description: a finished run
      required: [lease_token, outcome, result, profile_csv]
      properties:
        lease_token: {type: string, minLength: 1, maxLength: 128, pattern: '^[^\x00-\x1f\x7f-\x9f]*$'}
        outcome: {const: done}
        result:
          type: object
          description: >-
            hopper RunResult; its simulator_version must be the API's (else 409
            simulator_mismatch)
          required: [simulator_version, mass_flow_g_s]
          properties:
            simulator_version: {type: string}
            mass_flow_g_s: {type: number}
            mass_flow_se_g_s: {type: number}
            wall_time_s: {type: number}
        profile_csv: {type: string}
        error_kind: {type: [string, "null"]}
        fit:
          oneOf:
            - type: object
              additionalProperties: false
              required: [a0, a1, b0, b1]
              description: eq. (1) fitted to the run's profile (absent when the fit failed, see fit_error)
              properties:
                a0: {type: number}
                a1: {type: number}
                b0: {type: number}
                b1: {type: number}
            - type: "null"
        fit_error: {type: [string, "null"]}
        error: {type: [string, "null"], description: kept up to 4096 bytes (longer ones are cut and marked)}
        permanent: {type: boolean, description: retrying would fail the same way}
        placement: {$ref: "#/components/schemas/OptionalPlacement"}
    FailedResult:
      type: object
      additionalProperties: false
      description: a run that failed
      required: [lease_token, outcome]
      properties:
        lease_token: {type: string, minLength: 1, maxLength: 128, pattern: '^[^\x00-\x1f\x7f-\x9f]*$'}
        outcome: {const: failed}
        result: {type: [object, "null"], description: ignored}
        profile_csv: {type: [string, "null"], description: ignored}
        error_kind: {type: [string, "null"], pattern: "^[a-z0-9_]{1,64}$", description: "non_finite, blown_up_overlap, not_settled, no_flow, invalid_spec, io, …"}
        fit:
          oneOf:
            - type: object
              additionalProperties: false
              required: [a0, a1, b0, b1]
              description: eq. (1) fitted to the run's profile (absent when the fit failed, see fit_error)
              properties:
                a0: {type: number}
                a1: {type: number}
                b0: {type: number}
                b1: {type: number}
            - type: "null"
        fit_error: {type: [string, "null"]}
        error: {type: [string, "null"], description: kept up to 4096 bytes (longer ones are cut and marked)}
        permanent: {type: boolean, description: retrying would fail the same way}
        placement: {$ref: "#/components/schemas/OptionalPlacement"}
    OptionalPlacement:
      oneOf:
        - $ref: "#/components/schemas/Placement"
        - type: "null"
    DiagnosisOptions:
      type: object
      additionalProperties: false
      properties:
        alpha: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 0.5, default: 0.01, description: significance level (within-noise test; each candidate after Bonferroni)}
        mass_flow_se_g_s: {type: [number, "null"], exclusiveMinimum: 0, description: standard error of the measured ṁ (default 1 % of it)}
        effects:
          type: [array, "null"]
          minItems: 1
          items: {type: string, enum: [rolling_resistance, cohesion, glass_friction, rough_sidewalls, polydispersity]}
          description: only these candidates (default every one the model lacks; `none` is an answer, not a candidate)
        recalibrate_friction: {type: boolean, default: true}
    Effect:
      type: string
      enum: [rolling_resistance, cohesion, glass_friction, rough_sidewalls, polydispersity, none]
    Diagnosis:
      type: object
      required: [id, job_id, state, best_case_id, probe_jobs, cases_finished, cases_total]
      properties:
        id: {type: string}
        job_id: {type: string}
        state: {type: string, enum: [probing, recalibrating, done, failed]}
        created_at: {type: number}
        updated_at: {type: number}
        options: {$ref: "#/components/schemas/DiagnosisOptions"}
        best_case_id: {type: string}
        probe_jobs: {type: object, additionalProperties: {type: string}, description: effect → probe job id}
        recalibration_jobs: {type: object, additionalProperties: {type: string}, description: contender effect → its recalibration job id}
        recalibration_job_id: {type: [string, "null"], description: the recalibration job of the effect found}
        cases_finished: {type: integer}
        cases_total: {type: integer}
        error: {type: [string, "null"]}
        effect: {$ref: "#/components/schemas/Effect"}
        parameter:
          type: [object, "null"]
          properties:
            param: {type: string}
            value: {type: number}
            unit: {type: string}
        chi2_dof_before: {type: number, description: v_r χ²/dof of the best case}
        chi2_dof_after: {type: [number, "null"], description: v_r χ²/dof after adding the effect}
        conclusion: {type: string}
        n_observables: {type: integer}
        chi2_best: {type: number}
        chi2_friction_only: {type: number}
        friction_axes: {type: array, items: {type: string}}
        candidates:
          type: array
          description: the candidate table, best first
          items:
            type: object
            properties:
              effect: {$ref: "#/components/schemas/Effect"}
              param: {type: string}
              unit: {type: string}
              base_value: {type: number}
              probe_value: {type: number}
              delta_chi2: {type: number}
              explained_fraction: {type: number}
              delta_bic: {type: number}
              p_value: {type: number}
              p_value_adjusted: {type: number}
              estimate: {type: number}
              estimate_raw: {type: number}
              estimate_se: {type: number}
              physical: {type: boolean}
              significant: {type: boolean}
              probe_response: {type: number}
              why: {type: string}
        before: {type: object, description: "case_id, params, chi2_dof_vr, vr_rmse_cm_s, mass_flow_g_s, mass_flow_rel_err, d_a0…d_b1 (measured − model)"}
        after: {type: [object, "null"]}
        residual_before: {type: object, description: "per-bin residual (measured − model, cm/s, pulls), ṁ, Δa0…Δb1, ΔF(r), Δv_r0(r), χ², p-value"}
        residual_after: {type: [object, "null"]}
    Ranking:
      type: object
      properties:
        complete: {type: boolean}
        procedure: {type: string}
        metric: {type: string, enum: [rmse, chi2, score]}
        mass_flow_tolerance: {type: number}
        measured_mass_flow_g_s: {type: number}
        r_range_cm: {type: array, items: {type: number}, minItems: 2, maxItems: 2, description: the r range whose bins were compared}
        entries:
          type: array
          items: {$ref: "#/components/schemas/RankEntry"}
        refinement:
          type: object
          description: how refinement ended (jobs that asked for it)
          properties:
            rounds: {type: integer}
            cases: {type: integer}
            budget: {type: integer}
            reason: {type: string}
