-- KSI map database, schema version 4 (v2 added `vocabulary` and `global_descriptors`; v3 the build
-- stages' tables `build`, `keypoint_info`, `pairs`, `matches` and `tracks`, replacing the string
-- metadata keys `build_state`, `build_options` and `feature_options`; v4 `place_descriptors`, the
-- other retrieval descriptors; older files are refused with a message asking to rebuild the map).
--
-- One SQLite file per reference map (`ksi-map build march/` -> `march.map.db`), written and read
-- by the `ksi-mapdb` crate, which executes this file verbatim when it creates a map.
--
-- Identification: `PRAGMA application_id` is 0x4B53494D ("KSIM") and `PRAGMA user_version` is the
-- schema version; readers refuse any other pair. The `metadata` table repeats the version as
-- `schema_version`.
--
-- Conventions (see README.md): world right-handed, metres, z up; camera axes OpenCV (x right,
-- y down, z forward); image poses are stored as world_from_camera (camera-to-world), unlike
-- COLMAP, which stores cam_from_world; keypoints use the OpenCV pixel-centre convention ((0, 0)
-- is the centre of the top-left pixel). All blobs are little-endian and row-major.

PRAGMA application_id = 1263749453; -- 0x4B53494D, "KSIM"
PRAGMA user_version = 4;

-- Key/value metadata. Keys written by ksi-mapdb:
--   schema_version   "3"
--   feature_type     e.g. "sift", "orb"
--   descriptor_dim   e.g. "128"
--   ksi_params       JSON object (class list, alpha, ... as the mapper chose)
--   encoder          identity of the mask autoencoder (name + weights hash), "" without KSI
--   tool_version     e.g. "ksi-map 0.1.0"
--   source_session   the session folder the map was built from
--   created_unix     seconds since 1970 when the file was created
-- The build options and state are not metadata keys but the typed `build` table below.
CREATE TABLE metadata (
    key   TEXT PRIMARY KEY NOT NULL,
    value TEXT NOT NULL
) WITHOUT ROWID;

-- Intrinsics, as ksi_core::Camera. `distortion` is the JSON of ksi_core::camera::Distortion,
-- e.g. {"model":"plumb_bob","coeffs":[k1,k2,p1,p2,k3]}.
CREATE TABLE cameras (
    id         INTEGER PRIMARY KEY,            -- >= 1 (also the COLMAP camera id)
    model      TEXT    NOT NULL,               -- "pinhole"
    width      INTEGER NOT NULL CHECK (width > 0),
    height     INTEGER NOT NULL CHECK (height > 0),
    fx         REAL    NOT NULL,
    fy         REAL    NOT NULL,
    cx         REAL    NOT NULL,
    cy         REAL    NOT NULL,
    distortion TEXT    NOT NULL DEFAULT '{"model":"none","coeffs":[]}'
);

-- Posed images. The pose is world_from_camera: p_world = R(q) * p_cam + t, q = (qw, qx, qy, qz)
-- a unit quaternion.
CREATE TABLE images (
    id        INTEGER PRIMARY KEY,             -- >= 1 (also the COLMAP image id)
    name      TEXT    NOT NULL UNIQUE,         -- image path relative to the session folder
    stamp     REAL    NOT NULL,                -- seconds, as in session.json
    camera_id INTEGER NOT NULL REFERENCES cameras(id),
    qw REAL NOT NULL, qx REAL NOT NULL, qy REAL NOT NULL, qz REAL NOT NULL,
    tx REAL NOT NULL, ty REAL NOT NULL, tz REAL NOT NULL
);
CREATE INDEX images_camera ON images(camera_id);

-- Keypoints of one image: `count` records of (x, y, size, angle) as f32 little-endian,
-- 16 bytes each. x, y in pixels (OpenCV pixel centres), size = diameter in pixels,
-- angle in degrees as OpenCV's KeyPoint::angle (-1 when not computed).
CREATE TABLE keypoints (
    image_id INTEGER PRIMARY KEY REFERENCES images(id) ON DELETE CASCADE,
    count    INTEGER NOT NULL CHECK (count >= 0),
    data     BLOB    NOT NULL CHECK (length(data) = 16 * count)
);

-- Descriptors of one image: `count` rows of `dim` elements, row-major, `dtype` f32
-- (little-endian) or u8 (e.g. ORB's 256 bits as 32 bytes). kind 'plain' is the raw descriptor,
-- kind 'enriched' the KSI descriptor d' = L2(L2(d) + e) of the same keypoints (row k of both
-- belongs to keypoint k). Every image has a 'plain' row; 'enriched' is optional.
CREATE TABLE descriptors (
    image_id INTEGER NOT NULL REFERENCES images(id) ON DELETE CASCADE,
    kind     TEXT    NOT NULL CHECK (kind IN ('plain', 'enriched')),
    count    INTEGER NOT NULL CHECK (count >= 0),
    dim      INTEGER NOT NULL CHECK (dim > 0),
    dtype    TEXT    NOT NULL CHECK (dtype IN ('f32', 'u8')),
    data     BLOB    NOT NULL
        CHECK (length(data) = count * dim * (CASE dtype WHEN 'f32' THEN 4 ELSE 1 END)),
    PRIMARY KEY (image_id, kind)
) WITHOUT ROWID;

-- Triangulated points. `class` and `instance_track` name the object instance the point lies on
-- (class name as in ksi_core::Class, track id as in the annotations); NULL when the point lies
-- on no instance (or on one without a track id). track_length = number of observations.
CREATE TABLE points3d (
    id             INTEGER PRIMARY KEY,        -- >= 1 (also the COLMAP point id)
    x REAL NOT NULL, y REAL NOT NULL, z REAL NOT NULL,
    r INTEGER NOT NULL CHECK (r BETWEEN 0 AND 255),
    g INTEGER NOT NULL CHECK (g BETWEEN 0 AND 255),
    b INTEGER NOT NULL CHECK (b BETWEEN 0 AND 255),
    error          REAL    NOT NULL,           -- mean reprojection error, pixels
    track_length   INTEGER NOT NULL CHECK (track_length >= 0),
    class          TEXT CHECK (class IN ('building', 'pipe', 'pole', 'robot', 'trunk', 'vehicle')),
    instance_track INTEGER
);
CREATE INDEX points3d_instance ON points3d(class, instance_track);

-- Tracks: point `point_id` is seen as keypoint `keypoint` (0-based index into the image's
-- keypoints blob) of image `image_id`. A keypoint observes at most one point.
CREATE TABLE observations (
    image_id INTEGER NOT NULL REFERENCES images(id) ON DELETE CASCADE,
    keypoint INTEGER NOT NULL CHECK (keypoint >= 0),
    point_id INTEGER NOT NULL REFERENCES points3d(id) ON DELETE CASCADE,
    PRIMARY KEY (image_id, keypoint)
) WITHOUT ROWID;
CREATE INDEX observations_point ON observations(point_id);

-- Bag-of-visual-words vocabulary for retrieval without a pose prior (`ksi-loc query` without
-- `--prior`): `k` word centres of `dim` f32 (little-endian, row-major) learned by k-means from
-- the map's plain descriptors (binary descriptors are unpacked to one 0/1 float per bit), and
-- the idf weight of each word. At most one row.
CREATE TABLE vocabulary (
    id      INTEGER PRIMARY KEY CHECK (id = 1),
    k       INTEGER NOT NULL CHECK (k > 0),
    dim     INTEGER NOT NULL CHECK (dim > 0),
    centres BLOB    NOT NULL CHECK (length(centres) = 4 * k * dim),
    idf     BLOB    NOT NULL CHECK (length(idf) = 4 * k)
);

-- Global descriptor of each map image: its L2-normalised tf-idf word histogram over the
-- vocabulary (`dim` = vocabulary k, f32 little-endian).
CREATE TABLE global_descriptors (
    image_id INTEGER PRIMARY KEY REFERENCES images(id) ON DELETE CASCADE,
    dim      INTEGER NOT NULL CHECK (dim > 0),
    data     BLOB    NOT NULL CHECK (length(data) = 4 * dim)
);

-- Other whole-image retrieval descriptors (v4), one row per image and kind: `vlad` (VLAD over the
-- plain descriptors with the vocabulary's words, written by the vocabulary stage) and `layout`
-- (the semantic layout of the stable classes from the image's masks, written by the extract
-- stage). f32 little-endian, L2-normalised.
CREATE TABLE place_descriptors (
    image_id INTEGER NOT NULL REFERENCES images(id) ON DELETE CASCADE,
    kind     TEXT    NOT NULL CHECK (kind IN ('vlad', 'layout')),
    dim      INTEGER NOT NULL CHECK (dim > 0),
    data     BLOB    NOT NULL CHECK (length(data) = 4 * dim),
    PRIMARY KEY (image_id, kind)
);

-- ---------------------------------------------------------------- build stages (v3)
-- `ksi-map build` runs six stages (extract, pairs, match, tracks, triangulate, vocabulary); each
-- persists its output here (or in the tables above) in one transaction, and the build record
-- names the last completed one, so that an interrupted build resumes at the next stage and
-- `ksi-map build --from STAGE` re-runs from STAGE on an existing map.

-- The build record (at most one row): `options` is the JSON of ksi_mapdb::BuildParams (feature
-- kind, KSI on/off, keypoints per image, frames, SIFT settings, learned model path); `completed`
-- the last completed stage, NULL while the extraction runs.
CREATE TABLE build (
    id        INTEGER PRIMARY KEY CHECK (id = 1),
    completed TEXT CHECK (completed IN ('extract', 'pairs', 'match', 'tracks', 'triangulate', 'vocabulary')),
    options   TEXT NOT NULL
);

-- Per keypoint (same order as the keypoints blob): the class (ksi_core::Class index, 255 = none)
-- of the instance it lies on, the image colour under it (r, g, b) and the instance's track id
-- (u64 LE, 2^64 - 1 = none): 12 bytes each. Written by the extract stage, read by triangulate.
CREATE TABLE keypoint_info (
    image_id INTEGER PRIMARY KEY REFERENCES images(id) ON DELETE CASCADE,
    count    INTEGER NOT NULL CHECK (count >= 0),
    data     BLOB    NOT NULL CHECK (length(data) = 12 * count)
);

-- Image pairs to match (the pairs stage: k nearest camera centres, viewing angle below 30 deg).
CREATE TABLE pairs (
    image_id1 INTEGER NOT NULL REFERENCES images(id) ON DELETE CASCADE,
    image_id2 INTEGER NOT NULL REFERENCES images(id) ON DELETE CASCADE,
    PRIMARY KEY (image_id1, image_id2)
);

-- Verified matches of each pair (the match stage): `raw` matches before the epipolar check,
-- `count` kept ones as (keypoint of image 1, keypoint of image 2) u32 LE pairs.
CREATE TABLE matches (
    image_id1 INTEGER NOT NULL REFERENCES images(id) ON DELETE CASCADE,
    image_id2 INTEGER NOT NULL REFERENCES images(id) ON DELETE CASCADE,
    raw       INTEGER NOT NULL CHECK (raw >= 0),
    count     INTEGER NOT NULL CHECK (count >= 0),
    data      BLOB    NOT NULL CHECK (length(data) = 8 * count),
    PRIMARY KEY (image_id1, image_id2)
);

-- Tracks (the tracks stage): `count` >= 2 observations as (image id i64 LE, keypoint u32 LE),
-- 12 bytes each, one per image.
CREATE TABLE tracks (
    id    INTEGER PRIMARY KEY,
    count INTEGER NOT NULL CHECK (count >= 2),
    data  BLOB    NOT NULL CHECK (length(data) = 12 * count)
);
