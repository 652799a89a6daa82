openapi: 3.0.3
info:
  title: svodag-serve
  version: 0.1.0
  description: |
    Serves the Sparse Voxel DAG files under --root and builds new ones from
    meshes under --inputs or uploaded. Reading is public; POST and DELETE
    need `Authorization: Bearer TOKEN` when the server runs with
    --token-file. Every error is JSON: {"error": "...", "status": N}; no
    error names a file by its path on the server.
    Every response carries `Access-Control-Allow-Origin: *`.

    Any request may also get, before it is routed: 400 for a malformed
    message (a header name that is not a token, two Content-Lengths,
    Content-Length with Transfer-Encoding, a Content-Length that is not a
    number, HTTP/1.1 without Host or with two), 431 when the request line and headers exceed 16 KiB, 501 for a
    transfer coding other than chunked (these close the connection), and
    500 when the server fails. A method a path does not take gets 405 with
    Allow (before any token is asked for); OPTIONS on any path is the CORS
    preflight (204). A client whose request does not arrive in time
    (--header-timeout, --request-timeout) or that opens more than
    --max-connections-per-ip connections is disconnected without an answer.
servers:
  - url: http://127.0.0.1:8080
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
  schemas:
    Error:
      type: object
      required: [error, status]
      properties:
        error: {type: string}
        status: {type: integer}
    Dag:
      type: object
      required: [id, bytes, depth, voxels, created, source, checksum, url]
      properties:
        id: {type: string, pattern: '^[A-Za-z0-9_-][A-Za-z0-9._-]{0,127}$'}
        bytes: {type: integer}
        depth: {type: integer}
        voxels: {type: integer}
        created: {type: string, format: date-time, description: the file's modification time}
        source: {description: 'the "sources" of the file''s metadata (input file names and sizes), or null'}
        checksum: {type: string, description: 'XXH3-64 of the header (which covers every section), 16 hex digits; the ETag'}
        url: {type: string}
    Build:
      type: object
      required: [id, state, input, depth, mode, fill, created, url]
      properties:
        id: {type: string}
        state: {type: string, enum: [queued, running, done, failed, cancelled, waiting_for_disk], description: "waiting_for_disk: the build ran out of disk (the root's file system); its finished work is kept and it is queued again by itself once the file system has room (service/README.md); DELETE cancels it"}
        input: {type: string}
        depth: {type: integer}
        mode: {type: string}
        fill: {type: string}
        colour: {type: boolean, description: 'the build reads the mesh''s colour (false for colour=false and for a solid fill)'}
        colour_error: {type: integer, description: as --colour-error}
        created: {type: string, format: date-time}
        started: {type: string, format: date-time}
        finished: {type: string, format: date-time}
        stage: {type: string, description: 'while running: scan, partition, tiles, merge, write'}
        percent: {type: number, nullable: true, description: of the stage}
        eta_s: {type: number, nullable: true, description: seconds left in the stage}
        error: {type: string, description: "when failed or waiting_for_disk, the build's message (it names the file and the place, by the name the client gave), or the limit it exceeded: 'the build exceeded the time limit of S s', 'the build exceeded its limit of N voxels at tile T (...)', 'the build exceeded its limit of N bytes in its work directory ...', 'N bytes left on the file system of DIR, the build needs about M more for ...' (service/README.md)"}
        dag: {type: string, description: 'when done, the URL of the DAG'}
        url: {type: string}
  responses:
    BadRequest:
      description: malformed request, unknown parameter, invalid id or path
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
    NotFound:
      description: no such resource
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
    Unauthorized:
      description: a bearer token is needed (header WWW-Authenticate)
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
    HeadersTooLarge:
      description: the request line and headers exceed 16 KiB
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
    NotImplemented:
      description: a transfer coding other than chunked
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
    ServerError:
      description: the server failed, or the DAG under the root is not valid (the message says why)
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
    Unavailable:
      description: 'busy (out of file descriptors, or another preview being rendered), or the DAG is being validated (a new or changed file, past --validation-wait; the body says "validating": true); header Retry-After'
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
  parameters:
    DagId:
      name: id
      in: path
      required: true
      schema: {type: string, pattern: '^[A-Za-z0-9_-][A-Za-z0-9._-]{0,127}$'}
paths:
  /:
    get:
      summary: the viewer's index page, the DAGs with their previews, each linking to its view (HTML)
      description: |
        Served from the viewer's files (--web, default share/svodag/web beside
        the folder of svodag-serve), with Content-Security-Policy (no inline
        or evaluated script; requests only to this server), Referrer-Policy
        no-referrer and X-Content-Type-Options nosniff. HEAD gives the headers.
      responses:
        '200': {description: the page, content: {text/html: {schema: {type: string}}}}
        '404': {$ref: '#/components/responses/NotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
  /view/{id}:
    parameters: [{$ref: '#/components/parameters/DagId'}]
    get:
      summary: the viewer of one DAG (HTML; docs/viewing.md)
      description: |
        The page streams the DAG root level first with Range requests and
        traces it in WebGL2. Query (read by the page, not the server): lod,
        budget (MB), width, height, timing; the camera is in the fragment.
        Headers as for /. 404 when there is no such DAG or no viewer files.
      responses:
        '200': {description: the page, content: {text/html: {schema: {type: string}}}}
        '404': {$ref: '#/components/responses/NotFound'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
  /web/{name}:
    parameters:
      - name: name
        in: path
        required: true
        schema: {type: string, pattern: '^[a-z0-9_-][a-z0-9_.-]{0,63}$'}
    get:
      summary: a file of the viewer (script, shader, style sheet)
      description: |
        One name of a-z 0-9 _ . - (no "..", not starting with "."), ending in
        .html, .js, .css, .glsl, .png or .svg, a regular file of at most 4 MiB
        in the viewer's folder reached by no symlink; anything else is 404.
        Content-Type by the extension (text/javascript for .js, text/plain
        for .glsl), X-Content-Type-Options nosniff, Cache-Control no-cache.
      responses:
        '200':
          description: the file
          content:
            text/javascript: {schema: {type: string}}
            text/plain: {schema: {type: string}}
            text/css: {schema: {type: string}}
            text/html: {schema: {type: string}}
            image/png: {}
            image/svg+xml: {}
        '404': {$ref: '#/components/responses/NotFound'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
  /healthz:
    get:
      summary: liveness and readiness
      responses:
        '200':
          description: '{"status": "ok"}'
          content: {application/json: {schema: {type: object}}}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
  /metrics:
    get:
      summary: Prometheus text format
      description: |
        svodag_http_requests_total{route,status}, svodag_http_response_bytes_total,
        svodag_builds{state}, svodag_build_duration_seconds (histogram),
        svodag_validations_started_total, svodag_validations{state: queued, running},
        svodag_validation_waiting_requests.
      responses:
        '200': {description: metrics, content: {text/plain: {schema: {type: string}}}}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
  /v1/dags:
    get:
      summary: the DAGs under --root (valid files only)
      description: |
        Never waits for a validation: new and changed files are queued for
        the server's validators and named in `validating` until their
        verdict (then listed, or left out when they are not valid).
      responses:
        '200':
          description: the list
          content:
            application/json:
              schema:
                type: object
                required: [dags, validating]
                properties:
                  dags: {type: array, items: {$ref: '#/components/schemas/Dag'}}
                  validating: {type: array, items: {type: string}, description: ids of the files queued or being validated}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
  /v1/dags/{id}:
    parameters: [{$ref: '#/components/parameters/DagId'}]
    get:
      summary: the .svdag file
      description: |
        ETag is the header checksum; If-None-Match with it (weak comparison)
        gives 304, and so does If-Modified-Since not before Last-Modified
        when there is no If-None-Match. Range takes one or several byte
        ranges (at most 64): one gives 206 with Content-Range, several give
        206 multipart/byteranges; a position past the end (of any size) is
        416. If-Range with the ETag (strong) or the Last-Modified date gives
        the ranges, with anything else the whole file. Last-Modified,
        Content-Length, Accept-Ranges and Cache-Control (public, no-cache)
        come with it. A DAG is served only once it has been validated in
        full; builds rename whole files into place, so a half-written DAG is
        never served. A request for a new or changed file waits up to
        --validation-wait seconds (default 10) for its validation, holding
        no server thread, then is 503 with Retry-After.
      parameters:
        - {name: Range, in: header, schema: {type: string, example: 'bytes=0-4095'}}
        - {name: If-None-Match, in: header, schema: {type: string}}
        - {name: If-Modified-Since, in: header, schema: {type: string, example: 'Sun, 06 Nov 1994 08:49:37 GMT'}}
        - {name: If-Range, in: header, schema: {type: string}}
      responses:
        '200': {description: the file, content: {application/octet-stream: {}}}
        '206': {description: the ranges asked for, content: {application/octet-stream: {}, multipart/byteranges: {}}}
        '304': {description: not modified}
        '404': {$ref: '#/components/responses/NotFound'}
        '416':
          description: no range inside the file (Content-Range bytes */SIZE)
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '503': {$ref: '#/components/responses/Unavailable'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
    head:
      summary: the headers of GET, no body
      parameters:
        - {name: Range, in: header, schema: {type: string, example: 'bytes=0-4095'}}
        - {name: If-None-Match, in: header, schema: {type: string}}
        - {name: If-Modified-Since, in: header, schema: {type: string}}
        - {name: If-Range, in: header, schema: {type: string}}
      responses:
        '200': {description: headers}
        '206': {description: the headers of the ranges asked for}
        '304': {description: not modified}
        '404': {description: no such DAG}
        '416': {description: no range inside the file (Content-Range bytes */SIZE)}
        '503': {description: 'busy, or the DAG is being validated (Retry-After)'}
        '400': {description: 'malformed request or range, invalid id'}
        '431': {description: the request line and headers exceed 16 KiB}
        '500': {description: 'the file under the root is not a valid DAG, or the server failed'}
        '501': {description: a transfer coding other than chunked}
  /v1/dags/{id}/meta:
    parameters: [{$ref: '#/components/parameters/DagId'}]
    get:
      summary: header, level table (offset and bytes of each level in the file, XXH3) and metadata
      responses:
        '200':
          description: the description
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: string}
                  bytes: {type: integer}
                  checksum: {type: string}
                  header: {type: object, properties: {depth: {type: integer}, voxels: {type: integer}, origin: {type: array, items: {type: number}}, voxel_size: {type: number}, encoding: {type: string, enum: [plain, compact], description: 'compact: a version-2 file of compact levels (docs/compact.md)'}}}
                  levels:
                    type: array
                    items:
                      type: object
                      properties:
                        level: {type: integer}
                        kind: {type: string, enum: [interior, leaves, compact-interior, compact-leaves]}
                        offset: {type: integer}
                        bytes: {type: integer}
                        xxh3: {type: string}
                  attributes:
                    type: array
                    description: the values the file gives each octree node (docs/format.md, section 16); empty without
                    items:
                      type: object
                      properties:
                        name: {type: string, enum: [colour]}
                        type: {type: string, enum: [rgb8]}
                        encoding: {type: string, enum: [lossless, bounded-error]}
                        max_error: {type: integer, description: 'the largest error of a channel, in 8-bit units (0: lossless)'}
                        bytes: {type: integer}
                        sections:
                          type: array
                          description: where the attribute's sections lie in the file (docs/format.md, sections 13 and 16), in table order; what the viewer fetches with each level
                          items:
                            type: object
                            properties:
                              kind: {type: string, enum: [colour-directory, colour-counts, colour-data]}
                              level: {type: integer, description: 'counts: the DAG level; data: the octree level; directory: 0'}
                              offset: {type: integer}
                              bytes: {type: integer}
                              items: {type: integer, description: "the table entry's itemCount: nodes of the level (counts), cells (data), 1 (directory)"}
                              xxh3: {type: string, description: "the table entry's checksum, XXH3-64 of the section's bytes, 16 hex digits (the viewer checks what it fetched against it)"}
                  metadata: {type: object}
        '404': {$ref: '#/components/responses/NotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
  /v1/dags/{id}/preview.png:
    parameters: [{$ref: '#/components/parameters/DagId'}]
    get:
      summary: a picture of the DAG (primary rays traced no deeper than a pixel, Lambert, framed to fit), cached per DAG checksum and parameters
      description: |
        width × height is at most 4194304 pixels (2048²): more is 400. One
        picture is rendered at a time: a request for another one meanwhile
        gets 503 with Retry-After.
      parameters:
        - {name: width, in: query, schema: {type: integer, minimum: 1, maximum: 4096, default: 512}}
        - {name: height, in: query, schema: {type: integer, minimum: 1, maximum: 4096, default: 512}}
        - {name: azimuth, in: query, schema: {type: number, minimum: -360, maximum: 360, default: 35}}
        - {name: elevation, in: query, schema: {type: number, minimum: -90, maximum: 90, default: 20}}
      responses:
        '200': {description: the picture, content: {image/png: {}}}
        '404': {$ref: '#/components/responses/NotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '507':
          description: the picture could not be stored in the preview cache, its disk full (nothing is cached; the same request once there is room renders it)
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
  /v1/builds:
    post:
      summary: start a build
      description: |
        Either a JSON body naming a mesh under --inputs
        ({"input": "scan.ply", "depth": 14, "mode": "conservative", "fill": "surface"}),
        or the mesh itself as the body (any other Content-Type), streamed to
        disk and limited by --max-upload, with the parameters in the query
        string (format is required: ply, obj, stl, off, drc or glb; or zip or
        tar, an archive of a mesh and the files it names: OBJ + MTL + images,
        glTF + buffers + images). An archive is unpacked into the job's own
        folder, every member checked (a relative name without .. of at most
        1024 bytes and 16 folders, a regular file or a folder: no symlink,
        hardlink, device or FIFO; at most 1000 members; at most --max-upload
        bytes unpacked, else 413): a refused member is a 400 naming it. Its
        mesh is the one member with a mesh extension, or the member `mesh`
        names (several without `mesh`: 400). A build reads no file its mesh
        names outside that folder (an upload's) or outside --inputs: such a
        file (absolute, with .., a symlink out, not a regular file) fails
        the job naming the line or index that names it.
        Unknown parameters are refused. The token is checked before the body
        is read.
      security: [{bearer: []}]
      parameters:
        - {name: format, in: query, schema: {type: string, enum: [ply, obj, stl, off, drc, glb, zip, tar]}}
        - {name: mesh, in: query, description: 'an archive''s member to build (zip, tar)', schema: {type: string}}
        - {name: colour, in: query, description: 'read the mesh''s colour (docs/colour.md); a solid fill takes none', schema: {type: boolean, default: true}}
        - {name: colour_error, in: query, description: 'bound on each colour channel''s error, sRGB codes (--colour-error); with colour only', schema: {type: integer, minimum: 0, maximum: 255, default: 0}}
        - {name: depth, in: query, schema: {type: integer, minimum: 3, maximum: 20, default: 12}}
        - {name: mode, in: query, schema: {type: string, enum: [conservative, thin, sample, exact], default: conservative}}
        - {name: fill, in: query, schema: {type: string, enum: [surface, solid], default: surface}}
      requestBody:
        content:
          application/json:
            schema:
              type: object
              required: [input]
              additionalProperties: false
              properties:
                input: {type: string, description: 'a path relative to --inputs; no "..", not absolute, no symlink out of it'}
                depth: {type: integer, minimum: 3, maximum: 20, default: 12}
                mode: {type: string, enum: [conservative, thin, sample, exact], default: conservative}
                fill: {type: string, enum: [surface, solid], default: surface}
                colour: {type: boolean, default: true, description: 'read the mesh''s colour; true with fill solid is a 400'}
                colour_error: {type: integer, minimum: 0, maximum: 255, default: 0, description: as --colour-error; with colour only}
          application/octet-stream: {}
      responses:
        '202':
          description: queued (header Location = url)
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: string}
                  url: {type: string}
                  dag: {type: string, description: where the DAG will be once done}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '413':
          description: the upload (or JSON body, 64 KiB) is too large
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '507':
          description: "the disk is full or short: the upload could not be stored, the job's record did not fit, or the upload (its declared length before the body is read, its bytes as they arrive, an archive's members as they unpack) or a build from --inputs would take the free space under --disk-reserve, kept for the running builds"
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '503':
          description: --max-queued builds wait already (refused before the body is read), or another process holds the jobs database; Retry-After
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
  /v1/builds/{id}:
    parameters:
      - {name: id, in: path, required: true, schema: {type: string, pattern: '^[A-Za-z0-9_-][A-Za-z0-9._-]{0,127}$'}}
    get:
      summary: the build's state
      responses:
        '200': {description: the build, content: {application/json: {schema: {$ref: '#/components/schemas/Build'}}}}
        '404': {$ref: '#/components/responses/NotFound'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
    head:
      summary: the headers of GET, no body
      responses:
        '200': {description: headers}
        '404': {description: no such build}
        '400': {description: 'malformed request, invalid id'}
        '431': {description: the request line and headers exceed 16 KiB}
        '500': {description: the server failed}
        '501': {description: a transfer coding other than chunked}
    delete:
      summary: cancel it (a finished build is left as it is)
      description: The token is checked before the id.
      security: [{bearer: []}]
      responses:
        '200': {description: the build after the request, content: {application/json: {schema: {$ref: '#/components/schemas/Build'}}}}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '507':
          description: the cancel could not be recorded, the disk under the jobs database full; the build is as it was
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '400': {$ref: '#/components/responses/BadRequest'}
        '431': {$ref: '#/components/responses/HeadersTooLarge'}
        '500': {$ref: '#/components/responses/ServerError'}
        '501': {$ref: '#/components/responses/NotImplemented'}
