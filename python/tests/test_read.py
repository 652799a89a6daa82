"""svodag.open on local files: properties, voxels per level against the
command line's decode (export to OpenVDB, stats), dense, contains, rays
against the C++ tracer, damaged files, and the memory a coarse level takes."""

import json
import os
import shutil
import struct
import subprocess
import sys

import numpy as np
import pytest

import svodag
from conftest import meshes, run

DEPTH = 8


@pytest.fixture(scope="module", params=meshes(), ids=os.path.basename)
def file(request, built):
    return built(request.param, DEPTH)


def cli_voxels(cli, path, tmp_path, depth):
    """Every voxel as (x, y, z) rows: the CLI's export to an OpenVDB BoolGrid, read by OpenVDB's Python module."""
    # python3-openvdb (deploy/install-deps.sh): Debian's interpreter has it, a venv made
    # without --system-site-packages does not (bench/python/pip_install.sh).
    vdb = pytest.importorskip("pyopenvdb", reason="no pyopenvdb (python3-openvdb) in this interpreter")
    out = tmp_path / "export.vdb"
    run(cli, "export", "--vdb", path, str(out), "-f")
    grid = vdb.readAll(str(out))[0][0]
    dense = np.zeros((1 << depth,) * 3, dtype=bool)
    grid.copyToArray(dense, ijk=(0, 0, 0))
    assert grid.activeVoxelCount() == int(dense.sum())
    return np.argwhere(dense)


def rows(a):
    """Rows as a sorted set, for comparing cell lists whatever their order."""
    a = np.asarray(a, dtype=np.int64).reshape(-1, 3)
    return a[np.lexsort((a[:, 2], a[:, 1], a[:, 0]))]


def test_properties_match_the_cli(cli, file):
    dag = svodag.open(file)
    stats = json.loads(run(cli, "stats", file, "--json").stdout)
    assert dag.depth == DEPTH and dag.resolution == 1 << DEPTH
    assert dag.nodes_per_level == [level["dag_nodes"] for level in stats["levels"]]
    assert dag.voxel_count == dag.metadata["statistics"]["voxels"] == stats["voxels"]
    assert dag.voxel_size == dag.metadata["parameters"]["voxel_size"]
    assert dag.file_bytes == os.path.getsize(file)
    assert dag.attributes == {}
    info = run(cli, "info", file).stdout
    assert f"{dag.voxel_count}" in info
    corner = dag.to_world([[1, 2, 3]])
    assert np.allclose(corner, dag.origin + dag.voxel_size * np.array([1, 2, 3]))
    assert np.allclose((dag.voxel_to_world @ [1, 2, 3, 1])[:3], corner[0])
    assert np.array_equal(dag.to_voxel(corner + dag.voxel_size / 2), [[1, 2, 3]])


def test_voxels_equal_the_cli_decode_per_level(cli, file, tmp_path):
    dag = svodag.open(file)
    full = cli_voxels(cli, file, tmp_path, DEPTH)
    stats = json.loads(run(cli, "stats", file, "--json").stdout)
    svo_nodes = [level["svo_nodes"] for level in stats["levels"]]
    for level in range(1, DEPTH + 1):
        got = dag.voxels(level)
        assert got.dtype == np.int32 and got.shape[1] == 3
        want = np.unique(full >> (DEPTH - level), axis=0)
        assert np.array_equal(rows(got), rows(want)), f"level {level}"
        assert len(np.unique(got, axis=0)) == len(got)
        if level <= DEPTH - 2:
            assert len(got) == svo_nodes[level], f"level {level}: the CLI's SVO nodes"
    assert len(dag.voxels()) == dag.voxel_count


def test_voxels_come_in_morton_order(file):
    xyz = svodag.open(file).voxels().astype(np.uint64)
    key = np.zeros(len(xyz), dtype=np.uint64)
    for bit in range(DEPTH):
        for axis in range(3):
            key |= ((xyz[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + axis)
    assert np.all(np.diff(key.astype(np.int64)) > 0)


def test_box_and_dense_agree_with_voxels(file):
    dag = svodag.open(file)
    for level, lo, hi in [(DEPTH, (40, 10, 30), (200, 130, 99)), (5, (3, 0, 7), (30, 17, 19)), (DEPTH, (0, 0, 0), (0, 5, 5))]:
        every = dag.voxels(level)
        inside = np.all((every >= lo) & (every < hi), axis=1)
        boxed = dag.voxels(level, box=(lo, hi))
        assert np.array_equal(boxed, every[inside])
        dense = dag.dense((lo, hi), level)
        assert dense.dtype == np.bool_ and dense.shape == tuple(h - l for l, h in zip(lo, hi))
        assert np.array_equal(rows(np.argwhere(dense) + lo), rows(every[inside]))


def test_bad_levels_and_boxes_are_usage_errors(file):
    dag = svodag.open(file)
    for call in (lambda: dag.voxels(0), lambda: dag.voxels(DEPTH + 1), lambda: dag.dense(((0, 0), (1, 1))),
                 lambda: dag.dense(((5, 0, 0), (4, 1, 1)))):
        with pytest.raises(svodag.Error) as e:
            call()
        assert e.value.exit_code == 2


def test_contains_world_points(file):
    dag = svodag.open(file)
    occupied = dag.voxels()
    centres = dag.to_world(occupied) + dag.voxel_size / 2
    assert dag.contains(centres).all()
    free = np.argwhere(~dag.dense(((0, 0, 0), (dag.resolution,) * 3)))[::97]
    assert not dag.contains(dag.to_world(free) + dag.voxel_size / 2).any()
    coarse = dag.voxels(4)
    assert dag.contains(dag.to_world(coarse, 4) + dag.voxel_size, level=4).all()
    outside = dag.origin - 1
    assert not dag.contains([outside, [np.nan, 0, 0], dag.origin + 2 * dag.resolution * dag.voxel_size]).any()


def rays_around(dag, count, seed):
    """Rays from a sphere around the grid toward points inside it, and some along the axes from inside."""
    rng = np.random.default_rng(seed)
    centre = dag.origin + dag.resolution * dag.voxel_size / 2
    radius = dag.resolution * dag.voxel_size
    start = rng.normal(size=(count, 3))
    start = centre + radius * start / np.linalg.norm(start, axis=1, keepdims=True)
    target = dag.origin + rng.uniform(0.2, 0.8, size=(count, 3)) * dag.resolution * dag.voxel_size
    directions = target - start
    axis = np.zeros((count // 4, 3))
    axis[np.arange(count // 4), rng.integers(0, 3, count // 4)] = rng.choice([-1.0, 1.0], count // 4)
    inner = dag.origin + rng.uniform(0, 1, size=(count // 4, 3)) * dag.resolution * dag.voxel_size
    return np.concatenate([start, inner]), np.concatenate([directions, axis])


def test_raycast_equals_the_cpp_tracer(file, reference, tmp_path):
    dag = svodag.open(file)
    origins, directions = rays_around(dag, 4000, seed=7)
    got = dag.raycast(origins, directions, threads=3)
    (tmp_path / "rays").write_bytes(np.concatenate([origins, directions], axis=1).astype(np.float64).tobytes())
    run(reference, "trace", file, str(tmp_path / "rays"), str(tmp_path / "hits"))
    raw = (tmp_path / "hits").read_bytes()
    n = len(origins)
    want_t = np.frombuffer(raw, np.float64, n, 0)
    want_hit = np.frombuffer(raw, np.uint8, n, 8 * n).astype(bool)
    want_voxel = np.frombuffer(raw, np.int32, 3 * n, 9 * n).reshape(n, 3)
    want_normal = np.frombuffer(raw, np.int8, 3 * n, 21 * n).reshape(n, 3)
    assert 0.2 * n < want_hit.sum() < n
    assert np.array_equal(got.hit, want_hit)
    assert np.array_equal(got.distance, want_t)
    assert np.array_equal(got.voxel, want_voxel)
    assert np.array_equal(got.normal, want_normal)
    # The voxel hit is one that voxels() lists, and t_max cuts the hits.
    assert dag.contains(dag.to_world(got.voxel[got.hit]) + dag.voxel_size / 2).all()
    near = dag.raycast(origins, directions, t_max=float(np.median(want_t[want_hit])))
    assert near.hit.sum() < got.hit.sum() and np.all(near.distance[near.hit] <= np.median(want_t[want_hit]))
    one = dag.raycast(origins[3], directions[3])
    assert one.hit[0] == want_hit[3] and one.distance[0] == want_t[3]


def test_raycast_refuses_bad_rays(file):
    dag = svodag.open(file)
    with pytest.raises(svodag.Error, match="direction 0 is zero"):
        dag.raycast([[0, 0, 0]], [[0, 0, 0]])
    with pytest.raises(svodag.Error, match="2 origins for 3 directions"):
        dag.raycast(np.zeros((2, 3)), np.ones((3, 3)))
    with pytest.raises(svodag.Error, match=r"want an \(N, 3\) array"):
        dag.raycast(np.zeros((2, 4)), np.ones((2, 4)))


def section(path, index):
    """(offset, length) of section `index` from the file's table (docs/format.md, section 4)."""
    with open(path, "rb") as f:
        f.seek(80 + 40 * index)
        kind, level, offset, length, items, checksum = struct.unpack("<IIQQQQ", f.read(40))
    return offset, length


def verify_message(cli, path):
    """What `svodag verify` says of a bad file, without the 'svodag: error: ' prefix."""
    answer = subprocess.run([cli, "verify", path], capture_output=True, text=True)
    assert answer.returncode == 4, answer.stderr
    return answer.stderr.strip().removeprefix("svodag: error: ")


def test_a_damaged_level_is_an_error_naming_it_when_read(cli, built, tmp_path):
    check_a_damaged_level(cli, built(meshes()[0], DEPTH), tmp_path)


def check_a_damaged_level(cli, good, tmp_path):
    """A byte of level 4 of `good` (either version) flipped: read when level 5 is asked for, not before."""
    bad = str(tmp_path / "bad.svdag")
    shutil.copy(good, bad)
    offset, length = section(bad, 4)
    with open(bad, "r+b") as f:
        f.seek(offset + length // 2)
        byte = f.read(1)
        f.seek(offset + length // 2)
        f.write(bytes([byte[0] ^ 0x40]))
    dag = svodag.open(bad)  # the header, table and metadata are intact
    assert len(dag.voxels(4)) == len(svodag.open(good).voxels(4))  # levels 0-3 are
    with pytest.raises(svodag.Error) as e:
        dag.voxels(5)
    assert str(e.value) == f"{bad}: section 4 (interior level 4): checksum mismatch: the section is corrupt"
    assert str(e.value) == verify_message(cli, bad)
    assert e.value.exit_code == 4
    with pytest.raises(svodag.Error, match="section 4"):  # and again: nothing was kept of it
        dag.raycast([0, 0, 0], [1, 1, 1])


@pytest.mark.parametrize("damage, fault", [
    (lambda b: b[:40], "header: file is truncated: 40 bytes, the header alone needs 80"),
    (lambda b: b[:-1], "(metadata): file is truncated"),
    (lambda b: b"\x89SVD\n\x1a\n" + b[8:], "header: wrong magic bytes: the file was altered by a text-mode transfer"),
    (lambda b: b[:20] + b"\x01" + b[21:], "header: checksum mismatch: the header is corrupt"),
    (lambda b: b[:100] + bytes([b[100] ^ 1]) + b[101:], "section table: checksum mismatch"),
    (lambda b: b + b"\0" * 8, "end of file: 8 bytes follow the last section"),
    (lambda b: b[:-3] + b"}}}", "(metadata): checksum mismatch"),
], ids=["short", "cut", "textmode", "header", "table", "tail", "metadata"])
def test_a_damaged_file_is_an_error_naming_the_fault(cli, built, tmp_path, damage, fault):
    good = open(built(meshes()[0], DEPTH), "rb").read()
    bad = tmp_path / "bad.svdag"
    bad.write_bytes(damage(good))
    with pytest.raises(svodag.Error) as e:
        svodag.open(bad)
    assert fault in str(e.value) and str(e.value).startswith(str(bad) + ": ")
    assert str(e.value) == verify_message(cli, str(bad))


def test_missing_file(tmp_path):
    with pytest.raises(svodag.Error, match="nothing.svdag: cannot open for reading: No such file") as e:
        svodag.open(tmp_path / "nothing.svdag")
    assert e.value.exit_code == 5


RSS_SCRIPT = """
import sys, svodag
def mapped(path):
    # Resident bytes of the file's mapping in this process (/proc/self/smaps).
    rss, inside = 0, False
    for line in open("/proc/self/smaps"):
        if line[0] in "0123456789abcdef" and "-" in line.split()[0]:
            inside = line.rstrip().endswith(path)
        elif inside and line.startswith("Rss:"):
            rss += int(line.split()[1]) * 1024
    return rss
path, level = sys.argv[1], int(sys.argv[2])
dag = svodag.open(path)
cells = dag.voxels(level)
print(mapped(path), dag._native.prefix_bytes(level), len(cells))
dag.voxels()
print(mapped(path))
"""


def test_a_coarse_level_maps_only_the_bytes_before_it(built, tmp_path):
    path = built(meshes()[0], 11)
    size = os.path.getsize(path)
    script = tmp_path / "rss.py"
    script.write_text(RSS_SCRIPT)
    out = subprocess.run([sys.executable, str(script), path, "6"], capture_output=True, text=True, check=True,
                         env=os.environ).stdout.split()
    coarse, prefix, cells, full = int(out[0]), int(out[1]), int(out[2]), int(out[3])
    assert cells > 0 and prefix < size / 20
    # The prefix, the metadata at the end, and the kernel's fault-around (64 KiB) at each.
    assert coarse <= prefix + 4 * 65536, (coarse, prefix, size)
    assert full >= size * 0.9  # the measure sees a full read
