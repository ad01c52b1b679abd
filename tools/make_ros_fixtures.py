#!/usr/bin/env python3
"""Writes the small ROS fixture recordings under tests/fixtures/ros/ with the PyPI `rosbags` package
(a real ROS1/ROS2 serialiser, independent of our Rust code), plus expected.json with the values the
Rust ingest tests check (header stamps, K, D, world_from_camera per kept frame, pixel checksums).

    python3 -m venv /tmp/rosvenv && /tmp/rosvenv/bin/pip install rosbags numpy pillow
    /tmp/rosvenv/bin/python tools/make_ros_fixtures.py

Fixtures (all 32x24):
- blt_tiny.bag: ROS1 bag v2.0, bz2 chunks, BLT topic names: CompressedImage PNG, CameraInfo,
  compressedDepth (16UC1 PNG), nav_msgs/Odometry at 20 Hz, tf_static chain
  base_link -> zed_base -> zed_left_camera_optical_frame. Log times are 0.5 s after header stamps
  (ingest must use header stamps). 4 images; the last has no odometry within tolerance (dropped).
- gps_lz4.bag: ROS1, lz4 chunks: sensor_msgs/Image bgr8 on /cam/image_raw, /cam/camera_info,
  NavSatFix on /gps/fix moving in a straight line, no tf (identity optical fallback).
- blt_tiny_converted/: blt_tiny.bag converted by `rosbags-convert --dst-storage mcap
  --dst-typestore ros2_humble` (ROS 1 -> ROS 2 CDR in MCAP, the conversion path real BLT bags take).
- blt_tiny_ros2/ (rosbag2 folder, MCAP storage, ros2_humble typestore): same content as
  blt_tiny.bag, plus a raw rgba8 sensor_msgs/Image on /camera/image_raw.
"""
import hashlib, io, json, math, shutil, struct, subprocess, sys
from pathlib import Path

import numpy as np
from PIL import Image as PImage
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2, StoragePlugin
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

OUT = Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "ros"
W, H = 32, 24
T0 = 1_700_000_000  # seconds
K = [30.0, 0.0, 15.5, 0.0, 31.0, 11.5, 0.0, 0.0, 1.0]
D = [0.01, -0.02, 0.001, 0.002, 0.0]
TF_MSG = "geometry_msgs/TransformStamped[] transforms\n"


def typestore(store):
    ts = get_typestore(store)
    if "tf2_msgs/msg/TFMessage" not in ts.fielddefs:
        ts.register(get_types_from_msg(TF_MSG, "tf2_msgs/msg/TFMessage"))
    return ts


def rgb_frame(i):
    y, x = np.mgrid[0:H, 0:W]
    r = (x * 8 + i * 40) % 256
    g = (y * 10 + i * 17) % 256
    b = ((x + y) * 5 + i * 90) % 256
    return np.stack([r, g, b], axis=-1).astype(np.uint8)


def depth_frame(i):
    y, x = np.mgrid[0:H, 0:W]
    d = (1000 + x * 37 + y * 101 + i * 500).astype(np.uint16)
    d[0, 0] = 0  # no data
    return d


def png_bytes(arr):
    buf = io.BytesIO()
    PImage.fromarray(arr).save(buf, format="PNG")
    return buf.getvalue()


def sha(b):
    return hashlib.sha256(b).hexdigest()


# --- poses -------------------------------------------------------------------------------
def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def quat_rot(q, v):
    x, y, z, w = q
    p = quat_mul(quat_mul(q, (v[0], v[1], v[2], 0.0)), (-x, -y, -z, w))
    return p[:3]


def compose(a, b):  # (t, q) * (t, q)
    ta, qa = a
    tb, qb = b
    r = quat_rot(qa, tb)
    return ((ta[0] + r[0], ta[1] + r[1], ta[2] + r[2]), quat_mul(qa, qb))


def yaw_q(yaw):
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


# body (x fwd, y left, z up) from optical (x right, y down, z fwd)
OPTICAL = (-0.5, 0.5, -0.5, 0.5)
BASE_FROM_ZED = ((0.3, 0.0, 0.7), yaw_q(0.0))
ZED_FROM_OPT = ((0.0, 0.06, 0.0), OPTICAL)
BASE_FROM_CAM = compose(BASE_FROM_ZED, ZED_FROM_OPT)


def world_from_base(t):  # t seconds since T0; exact under lerp + slerp (constant rates about z)
    return ((0.5 * t, 0.1 * t, 0.0), yaw_q(0.2 * t))


def pose7(p):
    (t, q) = p
    return [t[0], t[1], t[2], q[0], q[1], q[2], q[3]]


# --- messages ----------------------------------------------------------------------------
def stamp(ts, t_rel, ros1):
    ns = T0 * 10**9 + round(t_rel * 1e9)
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), ns


def header(ts, t_rel, frame, ros1):
    st, ns = stamp(ts, t_rel, ros1)
    Hdr = ts.types["std_msgs/msg/Header"]
    return (Hdr(seq=0, stamp=st, frame_id=frame) if ros1 else Hdr(stamp=st, frame_id=frame)), ns


def camera_info(ts, t_rel, ros1):
    h, _ = header(ts, t_rel, "zed_left_camera_optical_frame", ros1)
    CI = ts.types["sensor_msgs/msg/CameraInfo"]
    roi = ts.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    P = np.array([K[0], 0, K[2], 0, 0, K[4], K[5], 0, 0, 0, 1, 0], dtype=np.float64)
    mats = {"d": np.array(D), "k": np.array(K), "r": np.eye(3).flatten(), "p": P}
    if ros1:  # ROS1 spells the matrices in upper case
        mats = {k.upper(): v for k, v in mats.items()}
    return CI(header=h, height=H, width=W, distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi, **mats)


def vec3(ts, v):
    return ts.types["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=v[2])


def quat(ts, q):
    return ts.types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])


def odometry(ts, t_rel, ros1):
    h, _ = header(ts, t_rel, "odom", ros1)
    (t, q) = world_from_base(t_rel)
    T = ts.types
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=t[0], y=t[1], z=t[2]), orientation=quat(ts, q))
    twist = T["geometry_msgs/msg/Twist"](linear=vec3(ts, (0.5, 0.1, 0)), angular=vec3(ts, (0, 0, 0.2)))
    return T["nav_msgs/msg/Odometry"](header=h, child_frame_id="base_link",
                                      pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                                      twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)))


def tf_static(ts, ros1):
    T = ts.types
    out = []
    for parent, child, (t, q) in [("base_link", "zed_base", BASE_FROM_ZED), ("zed_base", "zed_left_camera_optical_frame", ZED_FROM_OPT)]:
        h, _ = header(ts, 0.0, parent, ros1)
        out.append(T["geometry_msgs/msg/TransformStamped"](header=h, child_frame_id=child,
                   transform=T["geometry_msgs/msg/Transform"](translation=vec3(ts, t), rotation=quat(ts, q))))
    return T["tf2_msgs/msg/TFMessage"](transforms=out)


def compressed(ts, t_rel, fmt, data, ros1):
    h, ns = header(ts, t_rel, "zed_left_camera_optical_frame", ros1)
    return ts.types["sensor_msgs/msg/CompressedImage"](header=h, format=fmt, data=np.frombuffer(data, dtype=np.uint8)), ns


def raw_image(ts, t_rel, enc, arr, ros1):
    h, ns = header(ts, t_rel, "cam_optical", ros1)
    ch = arr.shape[2] if arr.ndim == 3 else 1
    return ts.types["sensor_msgs/msg/Image"](header=h, height=H, width=W, encoding=enc, is_bigendian=0, step=W * ch * arr.itemsize,
                                             data=np.frombuffer(arr.tobytes(), dtype=np.uint8)), ns


IMAGE_T = [0.02, 0.12, 0.22, 0.9]  # the last one is beyond odometry (dropped)
ODOM_T = [0.05 * k for k in range(8)]  # 0 .. 0.35 s
LOG_DELAY = 0.5


def blt_messages(ts, ros1):
    """(topic, type, log_time_ns, message) in log-time order."""
    msgs = []
    tfs = tf_static(ts, ros1)
    msgs.append(("/tf_static", "tf2_msgs/msg/TFMessage", 0.0, tfs))
    for t in ODOM_T:
        msgs.append(("/odometry/gps", "nav_msgs/msg/Odometry", t, odometry(ts, t, ros1)))
    for i, t in enumerate(IMAGE_T):
        img, _ = compressed(ts, t, "rgb8; png compressed rgb8", png_bytes(rgb_frame(i)), ros1)
        msgs.append(("/front/zed_node/rgb/image_rect_color/compressed", "sensor_msgs/msg/CompressedImage", t, img))
        msgs.append(("/front/zed_node/rgb/camera_info", "sensor_msgs/msg/CameraInfo", t, camera_info(ts, t, ros1)))
        cdepth = struct.pack("<iff", 0, 0.0, 0.0) + png_bytes(depth_frame(i))
        dm, _ = compressed(ts, t + 0.001, "16UC1; compressedDepth png", cdepth, ros1)
        msgs.append(("/depth_republish/compressedDepth", "sensor_msgs/msg/CompressedImage", t, dm))
    msgs.sort(key=lambda m: m[2])
    return [(tp, ty, (T0 * 10**9) + round((t + LOG_DELAY) * 1e9), m) for tp, ty, t, m in msgs]


def blt_expected():
    frames = []
    for i, t in enumerate(IMAGE_T[:3]):
        wfc = compose(world_from_base(t), BASE_FROM_CAM)
        frames.append({"stamp_ns": T0 * 10**9 + round(t * 1e9), "world_from_camera": pose7(wfc),
                       "rgb_sha256": sha(rgb_frame(i).tobytes()),
                       "depth_sha256": sha(depth_frame(i).astype("<u2").tobytes())})
    return {"width": W, "height": H, "k": K, "d": D, "base_from_camera": pose7(BASE_FROM_CAM),
            "images": len(IMAGE_T), "dropped_no_pose": 1, "frames": frames}


def write_bag1(path, messages, compression):
    if path.exists():
        path.unlink()
    w = Writer1(path)
    w.set_compression(compression)
    with w:
        conns = {}
        ts = typestore(Stores.ROS1_NOETIC)
        for topic, ty, log_ns, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, ty, typestore=ts, latching=1 if topic == "/tf_static" else 0)
            w.write(conns[topic], log_ns, ts.serialize_ros1(msg, ty))


# --- GPS fixture --------------------------------------------------------------------------
A = 6378137.0
F = 1 / 298.257223563
E2 = F * (2 - F)
ORIGIN = (53.268, -0.5245, 30.0)


def ecef(lat, lon, alt):
    la, lo = math.radians(lat), math.radians(lon)
    n = A / math.sqrt(1 - E2 * math.sin(la) ** 2)
    return ((n + alt) * math.cos(la) * math.cos(lo), (n + alt) * math.cos(la) * math.sin(lo), (n * (1 - E2) + alt) * math.sin(la))


def enu_to_geo(e, nn, u):
    la, lo = math.radians(ORIGIN[0]), math.radians(ORIGIN[1])
    sl, cl, sp, cp = math.sin(lo), math.cos(lo), math.sin(la), math.cos(la)
    # rows east, north, up in ECEF; transpose maps ENU to ECEF
    rows = [(-sl, cl, 0.0), (-sp * cl, -sp * sl, cp), (cp * cl, cp * sl, sp)]
    o = ecef(*ORIGIN)
    p = [o[j] + rows[0][j] * e + rows[1][j] * nn + rows[2][j] * u for j in range(3)]
    x, y, z = p
    lon = math.atan2(y, x)
    r = math.hypot(x, y)
    lat = math.atan2(z, r * (1 - E2))
    for _ in range(10):
        n = A / math.sqrt(1 - E2 * math.sin(lat) ** 2)
        h = r * math.cos(lat) + z * math.sin(lat) - A * math.sqrt(1 - E2 * math.sin(lat) ** 2)
        lat = math.atan2(z, r * (1 - E2 * n / (n + h)))
    h = r * math.cos(lat) + z * math.sin(lat) - A * math.sqrt(1 - E2 * math.sin(lat) ** 2)
    return math.degrees(lat), math.degrees(lon), h


GPS_HEADING = math.radians(30.0)
GPS_T = [0.1 * k for k in range(6)]
GPS_IMAGE_T = [0.05, 0.25, 0.45]


def gps_pos(t):  # ENU relative to the first fix (t = 0 at ORIGIN)
    s = 2.0 * t
    return (s * math.cos(GPS_HEADING), s * math.sin(GPS_HEADING), 0.0)


def gps_messages(ts):
    T = ts.types
    msgs = []
    for t in GPS_T:
        h, _ = header(ts, t, "gps", True)
        lat, lon, alt = enu_to_geo(*gps_pos(t))
        st = T["sensor_msgs/msg/NavSatStatus"](status=0, service=1)
        fix = T["sensor_msgs/msg/NavSatFix"](header=h, status=st, latitude=lat, longitude=lon, altitude=alt,
                                             position_covariance=np.zeros(9), position_covariance_type=0)
        msgs.append(("/gps/fix", "sensor_msgs/msg/NavSatFix", t, fix))
    for i, t in enumerate(GPS_IMAGE_T):
        bgr = rgb_frame(i)[:, :, ::-1].copy()
        img, _ = raw_image(ts, t, "bgr8", bgr, True)
        msgs.append(("/cam/image_raw", "sensor_msgs/msg/Image", t, img))
        ci = camera_info(ts, t, True)
        msgs.append(("/cam/camera_info", "sensor_msgs/msg/CameraInfo", t, ci))
    msgs.sort(key=lambda m: m[2])
    return [(tp, ty, T0 * 10**9 + round(t * 1e9), m) for tp, ty, t, m in msgs]


def gps_expected():
    frames = []
    for i, t in enumerate(GPS_IMAGE_T):
        wfc = compose((gps_pos(t), yaw_q(GPS_HEADING)), ((0.0, 0.0, 0.0), OPTICAL))
        frames.append({"stamp_ns": T0 * 10**9 + round(t * 1e9), "world_from_camera": pose7(wfc), "rgb_sha256": sha(rgb_frame(i).tobytes())})
    return {"width": W, "height": H, "k": K, "d": D, "images": len(GPS_IMAGE_T), "dropped_no_pose": 0, "frames": frames,
            "geo_origin": list(ORIGIN)}


def write_ros2(path, messages, extra):
    if path.exists():
        shutil.rmtree(path)
    ts = typestore(Stores.ROS2_HUMBLE)
    with Writer2(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for topic, ty, log_ns, msg in messages + extra:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, ty, typestore=ts)
            w.write(conns[topic], log_ns, ts.serialize_cdr(msg, ty))


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    ts1 = typestore(Stores.ROS1_NOETIC)
    write_bag1(OUT / "blt_tiny.bag", blt_messages(ts1, True), Writer1.CompressionFormat.BZ2)
    conv = OUT / "blt_tiny_converted"
    if conv.exists():
        shutil.rmtree(conv)
    subprocess.run([str(Path(sys.executable).parent / "rosbags-convert"), "--src", str(OUT / "blt_tiny.bag"), "--dst", str(conv),
                    "--dst-storage", "mcap", "--dst-typestore", "ros2_humble"], check=True)
    write_bag1(OUT / "gps_lz4.bag", gps_messages(ts1), Writer1.CompressionFormat.LZ4)
    ts2 = typestore(Stores.ROS2_HUMBLE)
    extra = []
    for i, t in enumerate(IMAGE_T):
        rgba = np.concatenate([rgb_frame(i), np.full((H, W, 1), 255, np.uint8)], axis=-1)
        img, _ = raw_image(ts2, t, "rgba8", rgba, False)
        extra.append(("/camera/image_raw", "sensor_msgs/msg/Image", T0 * 10**9 + round((t + LOG_DELAY) * 1e9), img))
    write_ros2(OUT / "blt_tiny_ros2", blt_messages(ts2, False), extra)
    exp = {"blt_tiny": blt_expected(), "gps_lz4": gps_expected(),
           "generator": "tools/make_ros_fixtures.py (rosbags " + __import__("importlib.metadata").metadata.version("rosbags") + ")"}
    (OUT / "expected.json").write_text(json.dumps(exp, indent=1) + "\n")
    for p in sorted(OUT.rglob("*")):
        if p.is_file():
            print(p.relative_to(OUT), p.stat().st_size)


if __name__ == "__main__":
    main()
