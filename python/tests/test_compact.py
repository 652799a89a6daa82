"""svodag.open on compact (version-2) files, read in place: every method
gives what it gives on the plain file of the same voxels, level by level;
a coarse level loads only the levels above it (over HTTP: test_url.py); a
damaged compact file is an Error naming the fault as `svodag verify` does."""

import ctypes
import ctypes.util
import os
import re
import shutil
import struct

import numpy as np
import pytest

import svodag
from conftest import meshes, run
from test_read import check_a_damaged_level, verify_message

DEPTH = 8

_xxh3 = ctypes.CDLL(ctypes.util.find_library("xxhash")).XXH3_64bits
_xxh3.restype, _xxh3.argtypes = ctypes.c_uint64, [ctypes.c_char_p, ctypes.c_size_t]


@pytest.fixture(scope="module")
def compacts(cli, built, tmp_path_factory):
    """compacts(mesh, depth) -> (plain path, {8: compact path, 48: compact path})."""
    folder = tmp_path_factory.mktemp("compact")
    cache = {}

    def make(mesh, depth):
        if (mesh, depth) not in cache:
            plain = built(mesh, depth)
            out = {}
            for group in (8, 48):
                out[group] = str(folder / f"{os.path.basename(plain)[:-6]}-c{group}.svdag")
                run(cli, "convert", plain, "-o", out[group], "--encoding", "compact", "--symmetry", str(group))
            cache[(mesh, depth)] = (plain, out)
        return cache[(mesh, depth)]

    return make


@pytest.fixture(scope="module", params=[(m, g) for m in meshes() for g in (8, 48)],
                ids=lambda p: f"{os.path.basename(p[0])}-{p[1]}")
def pair(request, compacts):
    """(plain Dag, compact Dag) of the same voxels."""
    mesh, group = request.param
    plain, compact = compacts(mesh, DEPTH)
    return svodag.open(plain), svodag.open(compact[group]), group


def test_properties(pair):
    plain, compact, group = pair
    assert compact.depth == plain.depth and compact.voxel_count == plain.voxel_count
    assert np.array_equal(compact.origin, plain.origin) and compact.voxel_size == plain.voxel_size
    assert compact.metadata == plain.metadata and compact.attributes == {}
    assert compact.encoding == "compact" and compact.symmetry_group == group
    assert plain.encoding == "plain" and plain.symmetry_group == 0
    # The compact levels' own node counts: fewer than the plain DAG's below the root.
    assert len(compact.nodes_per_level) == len(plain.nodes_per_level)
    assert sum(compact.nodes_per_level) < sum(plain.nodes_per_level)
    assert compact.file_bytes < plain.file_bytes


def test_cli_info_reads_the_compact_levels_the_table_lists(cli, pair):
    # svodag info walks each compact level in place; the reader takes the table's item counts.
    plain, compact, _ = pair
    info = run(cli, "info", compact.source).stdout
    levels = re.findall(r"^level +(\d+) +(\d+) nodes +(\d+) bytes", info, re.M)
    assert [int(n) for _, n, _ in levels] == compact.nodes_per_level
    assert sum(int(b) for _, _, b in levels) < compact.file_bytes
    assert f"voxels      {compact.voxel_count}\n" in info
    expanded = run(cli, "info", "--expand", compact.source).stdout
    assert [int(n) for n in re.findall(r"^plain level +\d+ +(\d+) nodes", expanded, re.M)] == plain.nodes_per_level


def test_voxels_and_dense_per_level(pair):
    plain, compact, _ = pair
    for level in range(1, DEPTH + 1):
        cells = compact.voxels(level)
        assert np.array_equal(cells, plain.voxels(level)), level  # the same cells in the same (Morton) order
        n = 1 << level
        box = ((n // 4, 0, n // 3), (n, n // 2 + 1, n))
        assert np.array_equal(compact.voxels(level, box), plain.voxels(level, box)), level
        assert np.array_equal(compact.dense(box, level), plain.dense(box, level)), level


def test_contains_per_level(pair):
    plain, compact, _ = pair
    rng = np.random.default_rng(7)
    size = compact.voxel_size * compact.resolution
    points = compact.origin + rng.uniform(-0.1, 1.1, (20000, 3)) * size
    # and the centres of set voxels, which a wrong transform would miss
    points = np.vstack([points, compact.to_world(plain.voxels()[::50] + 0.5)])
    for level in range(1, DEPTH + 1):
        got = compact.contains(points, level)
        assert np.array_equal(got, plain.contains(points, level)), level
        assert got.any()


def test_raycast_equals_the_plain_files(pair):
    plain, compact, _ = pair
    rng = np.random.default_rng(3)
    size = compact.voxel_size * compact.resolution
    centre = compact.origin + size / 2
    origins = centre + rng.normal(size=(5000, 3)) * size
    directions = centre + rng.uniform(-0.3, 0.3, (5000, 3)) * size - origins
    inside = centre + rng.uniform(-0.4, 0.4, (1000, 3)) * size  # rays that start inside the grid
    origins = np.vstack([origins, inside])
    directions = np.vstack([directions, rng.normal(size=(1000, 3))])
    a, b = compact.raycast(origins, directions), plain.raycast(origins, directions)
    assert b.hit.sum() > 1000
    for got, expected in zip(a, b):
        assert np.array_equal(got, expected)


def test_a_coarse_level_loads_only_the_levels_above_it(pair):
    _, compact, _ = pair
    fresh = svodag.open(compact.source)
    fresh.voxels(3)
    assert fresh._native.levels_loaded == 3  # the rest is neither read nor expanded
    fresh.contains([[0.0, 0.0, 0.0]], level=5)
    assert fresh._native.levels_loaded == 5


def reseal_section(data, index, change):
    """Section `index` changed by change(bytearray) and its checksum, the table's and the header's recomputed."""
    data = bytearray(data)
    entry = 80 + 40 * index
    _, _, offset, length, _, _ = struct.unpack_from("<IIQQQQ", data, entry)
    body = bytearray(data[offset : offset + length])
    change(body)
    data[offset : offset + length] = body
    struct.pack_into("<Q", data, entry + 32, _xxh3(bytes(body), length))
    sections = struct.unpack_from("<I", data, 16)[0]
    table = bytes(data[80 : 80 + 40 * sections])
    struct.pack_into("<Q", data, 64, _xxh3(table, len(table)))
    struct.pack_into("<Q", data, 72, _xxh3(bytes(data[:72]), 72))
    return bytes(data)


def empty_first_node(body):
    body[8] = body[9] = 0  # level 1's first node: a header with no child


def wrong_group(body):
    body[3] = 8 if body[3] == 48 else 48


@pytest.mark.parametrize("index, change, fault", [
    (1, empty_first_node, "level 1: node at byte 0 is empty"),
    (2, wrong_group, "level 2: byte 3: symmetry group differs from the root level's"),
    (DEPTH - 2, lambda b: b.__setitem__(slice(0, 8), bytes(8)),
     "leaf 0 (byte 0): not canonical: is empty"),
], ids=["empty-node", "group", "leaf"])
def test_a_damaged_compact_file_is_an_error_naming_the_fault(cli, compacts, tmp_path, index, change, fault):
    _, compact = compacts(meshes()[0], DEPTH)
    bad = tmp_path / "bad.svdag"
    bad.write_bytes(reseal_section(open(compact[48], "rb").read(), index, change))
    dag = svodag.open(bad)
    with pytest.raises(svodag.Error) as e:
        dag.voxels()
    assert str(e.value).startswith(f"{bad}: ") and fault in str(e.value), str(e.value)
    assert str(e.value) == verify_message(cli, str(bad))
    assert e.value.exit_code == 4
    if index < DEPTH - 2:  # the levels above the damage still read
        assert np.array_equal(dag.voxels(index), svodag.open(compact[48]).voxels(index))


def test_a_damaged_level_byte_is_a_checksum_mismatch(cli, compacts, tmp_path):
    check_a_damaged_level(cli, compacts(meshes()[0], DEPTH)[1][48], tmp_path)


def test_export_vdb_of_a_compact_file_walks_it_in_place(cli, compacts, tmp_path, monkeypatch):
    from test_read import cli_voxels
    plain, compact = compacts(meshes()[0], DEPTH)
    expected = cli_voxels(cli, plain, tmp_path, DEPTH)
    # Killed if the export expanded the compact levels to the plain DAG.
    monkeypatch.setenv("SVODAG_CRASH_AT", "svdag-expand-compact:1")
    for group in (8, 48):
        assert np.array_equal(cli_voxels(cli, compact[group], tmp_path, DEPTH), expected)
