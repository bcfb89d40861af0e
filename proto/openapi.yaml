openapi: 3.1.0
info:
  title: qmap remeshing service
  version: "1.0"
  description: |
    Semi-regular quad-only remeshing as a service (qmap-server). Upload a mesh
    (OBJ text or Draco bytes; OFF, PLY and STL are read too, the format is
    detected from the content), get a job; workers run the pipeline; fetch the
    remesh with UVs, its base domain and the quality metrics.

    Every error is `{"error": {"code": "...", "message": "..."}}`. With
    `--api-keys FILE` every `/v1` request needs `Authorization: Bearer KEY`
    and a job is visible only to the key that created it (404 for any other).
    The schemas under components/schemas are JSON Schema 2020-12 (OpenAPI
    3.1); the tests validate responses against them.
servers:
  - url: http://127.0.0.1:8080
security:
  - bearer: []
paths:
  /v1/jobs:
    post:
      summary: Submit a remesh job
      description: |
        Either the mesh as the raw body with options as query parameters
        (`curl --data-binary @bunny.obj 'http://127.0.0.1:8080/v1/jobs?target_vertices=5000'`),
        or multipart/form-data with a `mesh` file part and an optional
        `options` part holding a JSON object
        (`curl -F mesh=@bunny.obj -F 'options={"target_vertices":5000}' .../v1/jobs`).
        Query parameters apply on top of the options part. The mesh is read
        and validated before the job is accepted (415, 422); the pipeline
        runs later on a worker.
      parameters:
        - {name: base_quads, in: query, schema: {type: integer, minimum: 0}, description: "stop simplifying at this many base quads"}
        - {name: max_extraordinary, in: query, schema: {type: integer, minimum: 0}, description: "or at this many extraordinary vertices"}
        - {name: base_tolerance, in: query, schema: {type: number, minimum: 0}, description: "base domain deviation allowed, relative to the bounding-box diagonal"}
        - {name: extraordinary_goal, in: query, schema: {type: integer, minimum: -1}, description: "at the deviation stop, simplify on where the domain does not deviate yet toward at most this many extraordinary vertices; -1 = off (default)"}
        - {name: target_vertices, in: query, schema: {type: integer, minimum: 0}, description: "about this many output vertices"}
        - {name: level, in: query, schema: {type: integer, minimum: 0, maximum: 16}, description: "when > 0, each base quad becomes a 2^level grid"}
        - {name: feature_angle, in: query, schema: {type: number, minimum: 0, maximum: 180}, description: "dihedral angle (degrees) above which edges are feature curves; 0 = off"}
        - {name: keyframe_distance, in: query, schema: {type: number, minimum: 0}, description: "keyframe spacing relative to the diagonal"}
      requestBody:
        required: true
        content:
          application/octet-stream:
            schema: {type: string, contentMediaType: application/octet-stream}
          text/plain:
            schema: {type: string}
          multipart/form-data:
            schema:
              type: object
              required: [mesh]
              properties:
                mesh: {type: string, contentMediaType: application/octet-stream}
                options: {$ref: "#/components/schemas/Options"}
            encoding:
              options: {contentType: application/json}
      responses:
        "202":
          description: Accepted; the job is durable from now on.
          headers:
            Location: {description: "/v1/jobs/{id}", schema: {type: string}}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "413": {$ref: "#/components/responses/TooLarge"}
        "415": {$ref: "#/components/responses/UnsupportedFormat"}
        "422": {$ref: "#/components/responses/InvalidMesh"}
        "429": {$ref: "#/components/responses/QueueFull"}
        "503": {$ref: "#/components/responses/Unavailable"}
    get:
      summary: The caller's jobs, newest first
      parameters:
        - {name: status, in: query, schema: {$ref: "#/components/schemas/Status"}}
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 100, default: 20}}
        - {name: cursor, in: query, description: "next_cursor of the previous page", schema: {$ref: "#/components/schemas/JobId"}}
      responses:
        "200":
          description: One page of jobs.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/JobList"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
  /v1/jobs/{id}:
    parameters:
      - {$ref: "#/components/parameters/JobId"}
    get:
      summary: A job's status
      responses:
        "200":
          description: The job.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
    delete:
      summary: Cancel a queued or running job, or delete a finished one
      description: |
        A queued job is cancelled at once; a running one is marked cancelled
        and its pipeline stops at its next checkpoint (within a second). A
        job that has ended (succeeded, failed, cancelled) is deleted with its
        files.
      responses:
        "200":
          description: Cancelled; the job as it is now.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "204": {description: Deleted.}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
  /v1/jobs/{id}/result:
    parameters:
      - {$ref: "#/components/parameters/JobId"}
      - {name: format, in: query, schema: {type: string, enum: [obj, drc], default: obj}}
    get:
      summary: The remesh with its UVs
      description: |
        OBJ: quads (`f a/ta b/tb c/tc d/td`) with per-corner `vt`. Draco: quad k
        as triangles 2k = (a,b,c), 2k+1 = (a,c,d), sequential encoding, geometry
        metadata `qmap_quads = 1`, float32 positions and UVs (see README).
      responses:
        "200":
          description: The mesh file.
          content:
            model/obj: {schema: {type: string}}
            application/octet-stream: {schema: {type: string, contentMediaType: application/octet-stream}}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/NotReady"}
  /v1/jobs/{id}/base:
    parameters:
      - {$ref: "#/components/parameters/JobId"}
      - {name: format, in: query, schema: {type: string, enum: [obj, drc], default: obj}}
    get:
      summary: The base domain M^0 (quads)
      responses:
        "200":
          description: The mesh file.
          content:
            model/obj: {schema: {type: string}}
            application/octet-stream: {schema: {type: string, contentMediaType: application/octet-stream}}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/NotReady"}
  /v1/jobs/{id}/metrics:
    parameters:
      - {$ref: "#/components/parameters/JobId"}
    get:
      summary: Quality metrics of the remesh
      responses:
        "200":
          description: The metrics of proto/metrics.schema.json.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Metrics"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "409": {$ref: "#/components/responses/NotReady"}
  /v1/jobs/{id}/events:
    parameters:
      - {$ref: "#/components/parameters/JobId"}
    get:
      summary: Progress as server-sent events until the job ends
      description: |
        `event: progress` with the Job as `data` whenever status, stage or
        progress change; a final `event: end` with the ended Job, then the
        stream closes. `event: shutdown` when the server stops first; comment
        lines (`: keep-alive`) every 15 s of silence.
      responses:
        "200":
          description: The event stream.
          content:
            text/event-stream: {schema: {type: string}}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "503": {$ref: "#/components/responses/Unavailable"}
  /healthz:
    get:
      summary: The process is alive
      security: []
      responses:
        "200":
          description: Alive.
          content:
            application/json:
              schema:
                type: object
                required: [status]
                properties: {status: {const: ok}}
  /readyz:
    get:
      summary: The server can accept work (not shutting down, queue not full)
      security: []
      responses:
        "200":
          description: Ready.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Readiness"}
        "503":
          description: Not ready.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Readiness"}
  /metrics:
    get:
      summary: Prometheus metrics
      description: |
        qmap_jobs{status}, qmap_queue_depth, qmap_queue_capacity, qmap_workers,
        qmap_workers_busy, qmap_event_streams, qmap_job_duration_seconds
        (histogram), qmap_http_requests_total{code}.
      security: []
      responses:
        "200":
          description: Prometheus text format 0.0.4.
          content:
            text/plain: {schema: {type: string}}
components:
  securitySchemes:
    bearer: {type: http, scheme: bearer, description: "a key of the --api-keys file (only when the server has one)"}
  parameters:
    JobId:
      name: id
      in: path
      required: true
      schema: {$ref: "#/components/schemas/JobId"}
  responses:
    BadRequest:
      description: Bad options (the message names the option) or parameters.
      content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}
    Unauthorized:
      description: Missing or unknown API key.
      headers: {WWW-Authenticate: {schema: {type: string}}}
      content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}
    NotFound:
      description: No such job (or another key's job).
      content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}
    NotReady:
      description: The job has not succeeded (yet).
      content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}
    TooLarge:
      description: The body is over --max-upload-mb; refused before it is read in full.
      content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}
    UnsupportedFormat:
      description: The bytes are not a mesh format qmap reads.
      content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}
    InvalidMesh:
      description: The mesh fails validation (reader or repair messages), or has more faces than --max-faces.
      content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}
    QueueFull:
      description: --max-queued jobs are waiting; retry after Retry-After seconds.
      headers: {Retry-After: {schema: {type: integer}}}
      content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}
    Unavailable:
      description: Shutting down or too many connections; retry after Retry-After seconds.
      headers: {Retry-After: {schema: {type: integer}}}
      content: {application/json: {schema: {$ref: "#/components/schemas/Error"}}}
  schemas:
    JobId:
      type: string
      pattern: "^[0-9a-f]{32}$"
      description: 128 random bits as 32 lowercase hex digits
    Status:
      type: string
      enum: [queued, running, succeeded, failed, cancelled]
    Timestamp:
      type: [string, "null"]
      description: RFC 3339 UTC with milliseconds; null when it has not happened
      pattern: "^[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}\\.[0-9]{3}Z$"
    Options:
      type: object
      description: The core's option names (RemeshOptions); a job shows every option it runs with
      additionalProperties: false
      properties:
        base_quads: {type: integer, minimum: 0}
        max_extraordinary: {type: integer, minimum: 0}
        base_tolerance: {type: number, minimum: 0}
        extraordinary_goal: {type: integer, minimum: -1}
        target_vertices: {type: integer, minimum: 0}
        level: {type: integer, minimum: 0, maximum: 16}
        feature_angle: {type: number, minimum: 0, maximum: 180}
        keyframe_distance: {type: number, minimum: 0}
    ErrorDetail:
      type: object
      required: [code, message]
      additionalProperties: false
      properties:
        code: {type: string, pattern: "^[a-z_]+$", description: "stable machine-readable code, e.g. bad_option, non_orientable, timeout"}
        message: {type: string, minLength: 1}
    Error:
      type: object
      required: [error]
      additionalProperties: false
      properties:
        error: {$ref: "#/components/schemas/ErrorDetail"}
    Job:
      type: object
      required: [id, status, stage, progress, created_at, started_at, finished_at, options, input, error, links]
      additionalProperties: false
      properties:
        id: {$ref: "#/components/schemas/JobId"}
        status: {$ref: "#/components/schemas/Status"}
        stage:
          type: string
          description: 'pipeline stage while running (repair, split, simplify, map, resample, metrics; "retry: <stage>" while a remesh far off the input is made again at half the tolerance, the progress holding meanwhile); "" otherwise'
        progress: {type: number, minimum: 0, maximum: 1}
        created_at: {$ref: "#/components/schemas/Timestamp"}
        started_at: {$ref: "#/components/schemas/Timestamp"}
        finished_at: {$ref: "#/components/schemas/Timestamp"}
        options: {$ref: "#/components/schemas/Options"}
        input:
          type: object
          required: [format, vertices, faces]
          additionalProperties: false
          properties:
            format: {type: string, enum: ["obj", "drc", "off", "ply", "stl"]}
            vertices: {type: integer, minimum: 0}
            faces: {type: integer, minimum: 0}
        error:
          description: why a failed job failed (the core's code and message); null otherwise
          oneOf:
            - {type: "null"}
            - {$ref: "#/components/schemas/ErrorDetail"}
        attempts: {type: integer, minimum: 0, description: "times a worker started the job (more than 1 after a restart)"}
        links:
          type: object
          required: [self, events]
          properties:
            self: {type: string}
            events: {type: string}
            result: {type: string}
            result_drc: {type: string}
            base: {type: string}
            metrics: {type: string}
    JobList:
      type: object
      required: [jobs, next_cursor]
      additionalProperties: false
      properties:
        jobs:
          type: array
          items: {$ref: "#/components/schemas/Job"}
        next_cursor:
          description: pass as cursor for the next page; null on the last page
          oneOf:
            - {type: "null"}
            - {$ref: "#/components/schemas/JobId"}
    Readiness:
      type: object
      required: [status, queued, max_queued, workers, busy_workers]
      properties:
        status: {type: string, enum: [ready, queue_full, shutting_down]}
        queued: {type: integer, minimum: 0}
        max_queued: {type: integer, minimum: 1}
        workers: {type: integer, minimum: 1}
        busy_workers: {type: integer, minimum: 0}
    Metrics:
      $ref: "metrics.schema.json"
