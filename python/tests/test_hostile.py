"""Hostile input: damaged and changing files, odd file types, bad boxes and
arrays, and lying or stalling HTTP servers. Each is a clear svodag.Error,
never a crash, a hang or a silently wrong array."""

import contextlib
import ctypes
import ctypes.util
import http.server
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import svodag
from conftest import meshes, run

_xxh3 = ctypes.CDLL(ctypes.util.find_library("xxhash")).XXH3_64bits
_xxh3.restype, _xxh3.argtypes = ctypes.c_uint64, [ctypes.c_char_p, ctypes.c_size_t]


def reseal(data):
    """The header's table checksum and header checksum recomputed (docs/format.md)."""
    data = bytearray(data)
    sections = struct.unpack_from("<I", data, 16)[0]
    table = bytes(data[80 : 80 + 40 * min(sections, 64)])
    struct.pack_into("<Q", data, 64, _xxh3(table, len(table)))
    struct.pack_into("<Q", data, 72, _xxh3(bytes(data[:72]), 72))
    return bytes(data)


@pytest.fixture(scope="module")
def small(built):
    return built(meshes()[0], 6)


def everything(dag):
    """Every level's voxels, and a few rays: what a reader may walk."""
    out = [dag.voxels(level) for level in range(1, dag.depth + 1)]
    hits = dag.raycast(dag.origin - 1, [[1.0, 1.1, 0.9], [0.9, 1.0, 1.2]])
    return out + [hits.distance]


def test_every_damaged_header_or_table_byte_is_an_error_or_the_same_dag(small, tmp_path):
    good = open(small, "rb").read()
    expected = everything(svodag.open(small))
    sections = struct.unpack_from("<I", good, 16)[0]
    path = tmp_path / "damaged.svdag"
    for offset in [o for o in range(80 + 40 * sections) if o not in range(64, 80)]:
        for value in {good[offset] ^ 0xFF, good[offset] ^ 0x01, 0, 0x80}:
            data = bytearray(good)
            data[offset] = value
            path.write_bytes(reseal(data))
            try:
                got = everything(svodag.open(path))
            except svodag.Error as e:
                assert str(path) in str(e) and e.exit_code in (4, 5), (offset, value, str(e))
                continue
            # The origin and voxel size may change and stay valid; the cells may not.
            assert all(np.array_equal(a, b) for a, b in zip(got[:-1], expected[:-1])), (offset, value)


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "fifo.svdag"
    os.mkfifo(fifo)
    code = "import svodag, sys\ntry: svodag.open(sys.argv[1])\nexcept svodag.Error as e: print(e)"
    done = subprocess.run([sys.executable, "-c", code, str(fifo)], capture_output=True, text=True, timeout=20)
    assert done.stdout.strip() == f"{fifo}: not a regular file (a FIFO)"


def test_a_directory_a_symlink_loop_and_an_empty_file(tmp_path):
    os.symlink(tmp_path / "b", tmp_path / "a")
    os.symlink(tmp_path / "a", tmp_path / "b")
    (tmp_path / "empty.svdag").write_bytes(b"")
    for path, fault in [
        (tmp_path, "not a regular file"),
        (tmp_path / "a", "Too many levels of symbolic links"),
        (tmp_path / "empty.svdag", "header: file is truncated: 0 bytes"),
    ]:
        with pytest.raises(svodag.Error, match=fault):
            svodag.open(path)


def test_a_path_with_a_nul_byte_is_refused_not_cut_short(small):
    with pytest.raises(svodag.Error, match="NUL"):
        svodag.open(small + "\0.bak")
    assert svodag.open(os.fsencode(small)).depth == 6  # a bytes path is a path


@pytest.mark.parametrize("timeout", [0, -1, float("nan"), float("inf"), 1e300, "x", None])
def test_a_timeout_that_is_not_a_number_of_seconds_is_a_usage_error(timeout):
    with pytest.raises(svodag.Error, match="timeout .*: want a number of seconds") as e:
        svodag.open("http://127.0.0.1:9/x.svdag", timeout=timeout)  # refused before any request
    assert e.value.exit_code == 2


@pytest.mark.parametrize("url", ["http://[bad/x.svdag", "http://127.0.0.1:99999999999999999999/x.svdag"])
def test_a_url_that_urllib_cannot_parse_is_an_error_naming_it(url):
    with pytest.raises(svodag.Error) as e:  # not urllib's ValueError or OverflowError
        svodag.open(url, timeout=1)
    assert str(e.value).startswith(url) and e.value.exit_code == 5


def test_a_file_truncated_before_a_level_is_read_is_a_change_not_corruption(small, tmp_path):
    path = tmp_path / "t.svdag"
    shutil.copy(small, path)
    dag = svodag.open(path)
    os.truncate(path, 200)
    with pytest.raises(svodag.Error, match="the file changed or shrank while being read") as e:
        dag.voxels()
    assert e.value.exit_code == 5


def test_a_file_rewritten_in_place_after_loading_is_never_walked(small, tmp_path):
    """The levels validated are the levels walked: garbage written over the
    mapping afterwards (same size, same time) must not reach the walkers."""
    path = tmp_path / "r.svdag"
    shutil.copy(small, path)
    dag = svodag.open(path)
    dag.load()
    expected = everything(svodag.open(small))
    stat = os.stat(path)
    size = stat.st_size
    with open(path, "r+b") as f:
        f.seek(1000)
        f.write(np.random.default_rng(1).integers(0, 256, size - 1000, dtype=np.uint8).tobytes())
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    got = everything(dag)
    assert all(np.array_equal(a, b) for a, b in zip(got, expected))


def test_boxes_of_wrong_values_are_usage_errors(small):
    dag = svodag.open(small)
    for box in [
        ((0.5, 0, 0), (64, 64, 64)),  # never rounded silently
        ((float("nan"), 0, 0), (64, 64, 64)),
        "ab",
        ((0, 0), (1, 1)),
        np.zeros((2, 3)),
        ((0, 0, 0), ("1", 1, 1)),
    ]:
        with pytest.raises(svodag.Error, match="box") as e:
            dag.voxels(box=box)
        assert e.value.exit_code == 2
    # A box past the int64 range is the whole grid for voxels().
    assert np.array_equal(dag.voxels(box=((-(1 << 70), 0, 0), (1 << 70, 1 << 70, 1 << 70))), dag.voxels())
    assert np.array_equal(dag.voxels(box=np.array([[0, 0, 0], [64, 64, 64]])), dag.voxels())


def test_a_dense_box_too_large_is_refused_before_allocating(small):
    dag = svodag.open(small)
    for box in [((0, 0, 0), (1 << 20, 1 << 20, 1 << 20)), ((-(1 << 62), 0, 0), (1 << 62, 1, 1)),
                ((0, 0, 0), (1 << 40, 1 << 40, 1 << 40))]:
        with pytest.raises(svodag.Error, match="dense: the box holds") as e:
            dag.dense(box, 6)
        assert e.value.exit_code == 7
    part = dag.dense(((-5, -5, -5), (3, 3, 3)), 6)
    assert part.shape == (8, 8, 8) and not part[:5].any()


def tiny_dag(path, depth, node_words, leaf):
    """A version-1 file whose every interior level is the one node `node_words`
    (each child reference 0, to the same node) over the one brick `leaf`."""
    sections = [(1, l, 1, struct.pack(f"<{len(node_words)}I", *node_words)) for l in range(depth - 2)]
    sections += [(2, depth - 2, 1, struct.pack("<Q", leaf)), (3, 0, 2, b"{}")]
    children = bin(node_words[0]).count("1")
    return write_svdag(path, 1, depth, bin(leaf).count("1") * children ** (depth - 2), sections)


def write_svdag(path, version, depth, voxels, sections):
    """A file of (kind, level, itemCount, bytes) sections packed in order, every checksum made."""
    data = bytearray(80 + 40 * len(sections))
    data[:8] = b"\x89SVD\r\n\x1a\n"
    struct.pack_into("<IIII4dQ", data, 8, version, depth, len(sections), 0, 0.0, 0.0, 0.0, 1.0, voxels)
    for i, (kind, level, items, body) in enumerate(sections):
        data += bytes(-len(data) % 8)
        struct.pack_into("<IIQQQQ", data, 80 + 40 * i, kind, level, len(data), len(body), items, _xxh3(body, len(body)))
        data += body
    path.write_bytes(reseal(data))
    return str(path)


def test_the_memory_bound_is_a_cgroups_limit_where_lower(tmp_path):
    """In a container whose cgroup limit (/sys/fs/cgroup/memory.max) is below
    the machine's memory, voxels() is refused by that limit, not listed past
    it (where it would be killed): 2^21 rows of 12 bytes under a 1 MiB limit,
    mounted in a user namespace."""
    if subprocess.run(["unshare", "-rm", "true"], capture_output=True).returncode != 0:
        pytest.skip("no user namespace here to mount a cgroup limit in")
    line = tiny_dag(tmp_path / "line.svdag", 21, [0x3, 0, 0], 0x303)  # 2^21 voxels in a row
    script = ("import sys, svodag\n"
              "try:\n    print(len(svodag.open(sys.argv[1]).voxels(21)))\n"
              "except svodag.Error as e:\n    print(e.exit_code, e)\n")
    limited = subprocess.run(
        ["unshare", "-rm", "sh", "-c",
         'mount -t tmpfs none /sys/fs/cgroup && echo 1048576 >/sys/fs/cgroup/memory.max && exec "$@"',
         "sh", sys.executable, "-c", script, line], capture_output=True, text=True, check=True)
    assert limited.stdout.startswith("7 ") and "voxels: level 21 holds more than 87381 cells" in limited.stdout, \
        limited.stdout + limited.stderr
    free = subprocess.run([sys.executable, "-c", script, line], capture_output=True, text=True, check=True)
    assert free.stdout == f"{1 << 21}\n", free.stdout + free.stderr


def test_voxels_of_more_cells_than_memory_are_refused_before_listing(cli, tmp_path):
    """A few hundred bytes can hold 2^63 voxels: voxels() counts a level's
    cells from the DAG's nodes before it lists them, whatever the box."""
    full = tiny_dag(tmp_path / "full.svdag", 21, [0xFF] + [0] * 8, (1 << 64) - 1)
    line = tiny_dag(tmp_path / "line.svdag", 21, [0x3, 0, 0], 0x303)  # x = 0 .. 2^21-1 at y = z = 0
    paths = [full, line]
    for path in list(paths):  # and each as a compact file, counted in place
        run(cli, "convert", path, "-o", path + ".compact.svdag", "--encoding", "compact")
        paths.append(path + ".compact.svdag")
    big = 1 << 21
    for path in paths:
        dag = svodag.open(path)
        if "full" in path:
            for level, box in [(None, None), (12, None), (21, ((0, 0, 0), (big, big, 1))),
                               (21, ((3, 0, 1), (big, big, 3))), (16, ((5, 5, 5), (1 << 16, 9, 1 << 16)))]:
                started = time.monotonic()
                with pytest.raises(svodag.Error, match=r"voxels: level \d+ holds more than \d+ cells") as e:
                    dag.voxels(level, box)
                assert e.value.exit_code == 7 and time.monotonic() - started < 5, (path, level, box)
            assert len(dag.voxels(21, ((0, 0, 0), (big, 1, 2)))) == big * 2
        else:
            for level in (12, 15, 21):
                expected = np.zeros((1 << level, 3), dtype=np.int32)
                expected[:, 0] = np.arange(1 << level)
                assert np.array_equal(dag.voxels(level), expected), (path, level)
                box = ((5, 0, 0), (1 << level, 1 << level, 1 << level))
                assert np.array_equal(dag.voxels(level, box), expected[5:]), (path, level)


def test_levels_outside_the_file_are_usage_errors(small):
    dag = svodag.open(small)
    for call in [lambda: dag.load(99), lambda: dag.load(0), lambda: dag.to_world([[1, 2, 3]], level=-100),
                 lambda: dag.to_voxel([[1, 2, 3]], level=99), lambda: dag.voxels(level=2.5)]:
        with pytest.raises(svodag.Error, match="level") as e:
            call()
        assert e.value.exit_code == 2


def test_to_voxel_refuses_points_it_cannot_index(small):
    dag = svodag.open(small)
    assert np.array_equal(dag.to_voxel(dag.to_world([[1, 2, 3]]) + dag.voxel_size / 2), [[1, 2, 3]])
    for point in ([np.nan, 0, 0], [np.inf, 0, 0], [1e300, 0, 0]):  # astype(int64) gave -2**63
        with pytest.raises(svodag.Error, match="to_voxel: a point is not finite") as e:
            dag.to_voxel([point])
        assert e.value.exit_code == 2


def test_odd_arrays_for_contains_and_raycast(small):
    dag = svodag.open(small)
    points = dag.to_world(dag.voxels()[:50]) + dag.voxel_size / 2
    assert dag.contains(points).all()
    assert dag.contains(points.astype(">f8")).all()  # big-endian
    assert dag.contains(np.repeat(points, 2, axis=1)[:, ::2]).all()  # not contiguous
    assert not dag.contains(np.array([[np.nan, 0, 0], [np.inf, 0, 0], [-np.inf] * 3])).any()
    assert dag.contains(np.zeros((0, 3))).shape == (0,)
    origin, direction = dag.origin - 1, np.ones(3)
    hit = dag.raycast(origin, direction)
    assert not dag.raycast(origin, direction, t_max=-5).hit.any()
    be = dag.raycast(origin.astype(">f8"), direction.astype(">f4"))
    assert np.array_equal(be.distance, hit.distance)
    assert dag.raycast(np.zeros((0, 3)), np.zeros((0, 3))).distance.shape == (0,)
    for origins, directions in [(origin, np.zeros(3)), (origin, [np.nan, 1, 0]), ([np.inf, 0, 0], direction),
                                (np.zeros((2, 3)), np.ones((3, 3))), (np.zeros((2, 2)), direction)]:
        with pytest.raises(svodag.Error):
            dag.raycast(origins, directions)


def test_more_threads_than_can_start_is_not_a_crash(small):
    """threads=3000 under a 2 GB address space: thread stacks run out long
    before, and a thread that cannot start used to abort the process."""
    code = """if True:
        import resource, sys, numpy as np, svodag
        dag = svodag.open(sys.argv[1])
        rays = np.random.default_rng(0).random((64 * 3000, 3)) * 2 - 1 + dag.origin
        one = dag.raycast(rays, [1.0, 1.1, 0.9], threads=1).distance
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))
        many = dag.raycast(rays, [1.0, 1.1, 0.9], threads=3000).distance
        print(np.array_equal(one, many))"""
    done = subprocess.run([sys.executable, "-c", code, small], capture_output=True, text=True, timeout=120)
    assert (done.returncode, done.stdout.strip()) == (0, "True"), done.stderr


class Hostile(http.server.BaseHTTPRequestHandler):
    """Serves server.data with range answers spoiled by server.mode."""

    protocol_version = "HTTP/1.1"
    modes = ("whole", "redirect-file", "etag", "lying-total", "other-range", "short", "longer", "gigantic", "stall",
             "silent", "trickle-headers", "redirect-ftp", "total-past-u64", "total-of-5000-digits",
             "redirect-bad-ipv6", "redirect-long-label", "redirect-huge-port",
             "endless-continue")

    def log_message(self, *args):
        pass

    def do_GET(self):
        data, mode = self.server.data, self.server.mode
        lo, hi = map(int, self.headers["Range"].removeprefix("bytes=").split("-"))
        hi = min(hi, len(data) - 1)
        body, first = data[lo : hi + 1], lo == 0
        if mode == "whole":
            self.send_response(200)
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)
            return
        if mode == "silent" and not first:
            time.sleep(3)  # nothing at all, not even the status line
        if mode == "endless-continue" and not first:
            # Interim answers, each whole and quick: http.client skips them in a loop of its own.
            with contextlib.suppress(OSError):
                for _ in range(20000):  # 20 s, then it gives up (the test's bound is 10 s)
                    self.wfile.write(b"HTTP/1.1 100 Continue\r\n\r\n")
                    self.wfile.flush()
                    time.sleep(0.001)
            self.close_connection = True
            return
        if mode == "trickle-headers" and not first:
            # The status line, then one header a byte at a time, each quick:
            # http.client reads these itself, under no deadline of its own.
            self.wfile.write(b"HTTP/1.1 206 Partial Content\r\nX-Slow: ")
            with contextlib.suppress(OSError):  # the reader gave up and shut its socket
                for _ in range(400):  # 20 s, then it gives up (the test's bound is 10 s)
                    self.wfile.write(b"x")
                    self.wfile.flush()
                    time.sleep(0.05)
            self.close_connection = True
            return
        locations = {"redirect-file": "file:///etc/passwd", "redirect-ftp": self.server.ftp,
                     "redirect-bad-ipv6": "http://[bad/x.svdag", "redirect-long-label": f"http://{'a' * 300}.com/",
                     "redirect-huge-port": "http://127.0.0.1:99999999999999999999/x.svdag"}
        if mode in locations:
            self.send_response(302)
            self.send_header("Location", locations[mode])
            self.send_header("Content-Length", "0")
            self.end_headers()
            return
        self.send_response(206)
        self.send_header("ETag", '"2"' if mode == "etag" and not first else '"1"')
        total = len(data) + (8 if mode == "lying-total" else 0)
        total = {"total-past-u64": str(2**64 + 5), "total-of-5000-digits": "1" + "0" * 5000}.get(mode, total)
        start = lo + (8 if mode == "other-range" and not first else 0)
        self.send_header("Content-Range", f"bytes {start}-{hi}/{total}")
        if mode == "longer" and not first:  # no length: the body ends when the connection closes
            self.end_headers()
            self.wfile.write(body + b"extra")
            self.close_connection = True
            return
        self.send_header("Content-Length", str(1 << 60 if mode == "gigantic" and not first else len(body)))
        self.end_headers()
        if mode == "short" and not first:
            self.wfile.write(body[: len(body) // 2])
            self.close_connection = True
        elif mode == "stall" and not first:
            for i in range(len(body)):  # a byte at a time: each read is quick, the whole never ends
                self.wfile.write(body[i : i + 1])
                self.wfile.flush()
                time.sleep(0.05)
        else:
            self.wfile.write(body)
            if mode == "gigantic":
                self.close_connection = True


@pytest.fixture(scope="module")
def hostile(small):
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Hostile)
    server.daemon_threads = True
    server.data = open(small, "rb").read()
    ftp = socket.create_server(("127.0.0.1", 0))  # connects, never speaks
    server.ftp = f"ftp://127.0.0.1:{ftp.getsockname()[1]}/x.svdag"
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield server
    server.shutdown()
    ftp.close()


@pytest.mark.parametrize(
    "mode, fault",
    [
        ("whole", "answered 200 to a range request"),
        ("redirect-file", "Redirection to url 'file:///etc/passwd' is not allowed"),
        ("redirect-bad-ipv6", "x.svdag: Invalid IPv6 URL"),
        ("redirect-long-label", "x.svdag: encoding with 'idna' codec failed"),
        ("redirect-huge-port", "x.svdag: .*too large"),
        ("total-past-u64", "a range answer without a valid Content-Range"),
        ("total-of-5000-digits", "a range answer without a valid Content-Range"),
        ("redirect-ftp", "Redirection to url 'ftp://127.0.0.1:.*' is not allowed"),
        ("etag", "the file changed on the server while being read"),
        ("lying-total", "8 bytes follow the last section"),
        ("other-range", r"asked for bytes 80-\d+, got 88-\d+"),
        ("short", r"asked for bytes 80-\d+, the answer ended after \d+"),
        ("longer", r"asked for bytes 80-\d+, the answer holds more than the \d+ bytes of its range"),
        ("gigantic", None),  # only the bytes asked for are read
        ("stall", r"asked for bytes 80-\d+: no answer within 1 s"),
        ("silent", r"asked for bytes 80-\d+: no answer within 1 s"),
        ("trickle-headers", r"asked for bytes 80-\d+: no answer within 1 s"),
        ("endless-continue", r"asked for bytes 80-\d+: no answer within 1 s"),
    ],
    ids=lambda v: v if v in Hostile.modes else "",
)
def test_a_lying_or_stalling_server_is_an_error(hostile, small, mode, fault):
    hostile.mode = mode
    url = f"http://127.0.0.1:{hostile.server_port}/x.svdag"
    started = time.monotonic()
    if fault is None:
        assert np.array_equal(svodag.open(url, timeout=1).voxels(), svodag.open(small).voxels())
    else:
        with pytest.raises(svodag.Error, match=fault) as e:
            svodag.open(url, timeout=1).voxels()
        assert e.value.exit_code in (4, 5)
    assert time.monotonic() - started < (10 if mode in ("trickle-headers", "endless-continue") else 30)
    hostile.mode = ""
    assert np.array_equal(svodag.open(url).voxels(), svodag.open(small).voxels())


def reseal_section(data, index):
    """Section ``index``'s checksum in the table recomputed, then the header's."""
    data = bytearray(data)
    entry = 80 + 40 * index
    offset, length = struct.unpack_from("<QQ", data, entry + 8)
    struct.pack_into("<Q", data, entry + 32, _xxh3(bytes(data[offset : offset + length]), length))
    return reseal(data)


def test_damaged_level_bytes_with_resealed_checksums_are_errors_or_the_same_dag(small, tmp_path):
    """The node structure and references are checked, not only the checksums:
    levels rewritten consistently (references out of range, into the middle
    of a node, empty masks) never reach the walkers."""
    good = open(small, "rb").read()
    sections = struct.unpack_from("<I", good, 16)[0]
    path = tmp_path / "damaged.svdag"
    for index in range(sections - 1):  # the levels, not the metadata
        offset, length = struct.unpack_from("<QQ", good, 80 + 40 * index + 8)
        step = max(1, length // 160)  # about 160 bytes a level: seconds, not minutes
        for at in range(offset, offset + length, step):
            for value in (good[at] ^ (0xFF if at // step % 2 else 0x01),):
                data = bytearray(good)
                data[at] = value
                path.write_bytes(reseal_section(data, index))
                try:
                    dag = svodag.open(path)
                    got = everything(dag)
                except svodag.Error as e:
                    assert str(path) in str(e) and e.exit_code == 4, (at, value, str(e))
                    continue
                # Another valid DAG: its levels agree with its voxels and its count.
                voxels = got[dag.depth - 1]
                assert len(voxels) == dag.voxel_count, (at, value)
                for level in range(1, dag.depth):
                    coarse = np.unique(voxels >> (dag.depth - level), axis=0)
                    assert np.array_equal(np.unique(got[level - 1], axis=0), coarse), (at, value, level)


def test_build_refuses_arguments_it_would_change(tmp_path):
    mesh, out = meshes()[0], tmp_path / "x.svdag"
    for kwargs, fault in [
        ({"depth": 6.7}, "depth must be an integer, got 6.7"),  # never cut to 6
        ({"depth": "6"}, "depth must be an integer"),
        ({"depth": 6, "threads": 1.5}, "threads must be an integer"),
        ({"depth": 6, "progress": 5}, "progress must be callable"),
        ({"depth": -3}, "--depth: Value -3 not in range 3 to 21"),
    ]:
        with pytest.raises(svodag.Error, match=fault) as e:
            svodag.build(mesh, out, **kwargs)
        assert e.value.exit_code == 2
    assert not out.exists()


def test_build_takes_an_input_named_like_an_option(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shutil.copy(meshes()[0], tmp_path / "-scan.ply")
    summary = svodag.build("-scan.ply", "x.svdag", depth=4)
    assert summary["depth"] == 4 and svodag.open("x.svdag").voxel_count == summary["voxels"]


def test_a_progress_callback_that_raises_stops_the_build_and_keeps_its_work(tmp_path, monkeypatch):
    # The build is held at its first journaled tile, so it is still running
    # (its work directory made) when the callback raises on the tiles stage.
    def fail(event):
        if event.get("stage") == "tiles":
            raise ValueError("from the callback")

    out = tmp_path / "x.svdag"
    monkeypatch.setenv("SVODAG_CRASH_AT", "tile-journaled:1:stop")
    with pytest.raises(ValueError, match="from the callback"):
        svodag.build(meshes()[0], out, depth=8, progress=fail)
    monkeypatch.delenv("SVODAG_CRASH_AT")
    assert not out.exists() and os.path.isdir(str(out) + ".work")
    assert svodag.build(meshes()[0], out, depth=8)["depth"] == 8  # and the same call continues


STUBBORN_CLI = """#!/bin/sh
# A build that takes its time to stop: SIGTERM is noted, not obeyed.
echo $$ > "$STUBBORN_DIR/pid"
trap 'touch "$STUBBORN_DIR/term"' TERM
while :; do sleep 0.1; done
"""


def test_a_second_ctrl_c_while_stopping_still_ends_the_build(tmp_path):
    """The second Ctrl-C, while build() waits for the child to stop, used to
    leave it running on its own (its own session: nothing else stops it)."""
    cli = tmp_path / "svodag"
    cli.write_text(STUBBORN_CLI)
    cli.chmod(0o755)
    env = dict(os.environ, SVODAG_CLI=str(cli), STUBBORN_DIR=str(tmp_path))
    script = "import svodag\ntry: svodag.build('in.ply', 'out.svdag', depth=5)\nexcept KeyboardInterrupt: print('interrupted')"
    python = subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE, text=True)

    def wait_for(name):
        while not (tmp_path / name).exists():
            assert python.poll() is None
            time.sleep(0.05)

    wait_for("pid")
    pid = int((tmp_path / "pid").read_text())
    python.send_signal(signal.SIGINT)
    wait_for("term")  # build() is now waiting for it to stop
    python.send_signal(signal.SIGINT)
    assert python.wait(timeout=60) != 0 or python.stdout.read() == "interrupted\n"
    with pytest.raises(ProcessLookupError):
        for _ in range(100):  # killed, and reaped by build(): gone at once
            os.kill(pid, 0)
            time.sleep(0.1)
