"""Colour files (docs/format.md, section 16): the levels found through the
colour sections between them, the colours of each level in the order of its
voxels, equal to the C++ decode, and damaged colour sections refused."""

import struct

import numpy as np
import pytest

import svodag
from conftest import run, tool
from test_hostile import reseal_section

DEPTH = 6


@pytest.fixture(scope="module")
def files(cli, tmp_path_factory):
    """The avocado PLY (vertex colours) lossless, with error 4, and without colour."""
    import os

    mesh = os.path.join(tool("SVODAG_SOURCE_DIR"), "tests", "data", "avocado_lite.ply")
    folder = tmp_path_factory.mktemp("colour")
    out = {}
    for name, extra in {"lossless": [], "error4": ["--colour-error", "4"], "plain": ["--no-colour"]}.items():
        out[name] = str(folder / f"{name}.svdag")
        run(cli, "build", mesh, "-o", out[name], "--depth", str(DEPTH), "--progress", "none", *extra)
    return out


def reference_colours(reference, path, level, tmp_path):
    """ColourAttribute::levelColours of the C++ reader (python/tests/reference.cpp)."""
    out = tmp_path / f"colours-{level}"
    run(reference, "colours", path, str(level), str(out))
    return np.fromfile(out, dtype=np.uint8).reshape(-1, 3)


def test_colour_files_have_the_geometry_of_the_same_build_without_colour(files):
    plain = svodag.open(files["plain"])
    assert not plain.has_colour and plain.colour_error is None
    for name in ("lossless", "error4"):
        dag = svodag.open(files[name])
        assert dag.has_colour and dag.encoding == "plain"
        assert dag.metadata["parameters"]["depth"] == DEPTH  # the last section, after the colour
        assert dag.nodes_per_level == plain.nodes_per_level
        assert dag.voxel_count == plain.voxel_count
        for level in range(1, DEPTH + 1):
            assert np.array_equal(dag.voxels(level), plain.voxels(level)), (name, level)


def test_colours_equal_the_cpp_decode_in_the_order_of_the_voxels(files, reference, tmp_path):
    lossless, bounded = svodag.open(files["lossless"]), svodag.open(files["error4"])
    assert lossless.colour_error == 0 and bounded.colour_error == 4
    for level in range(1, DEPTH + 1):
        exact = lossless.colours(level)
        assert exact.dtype == np.uint8 and exact.shape == (len(lossless.voxels(level)), 3)
        assert np.array_equal(exact, reference_colours(reference, files["lossless"], level, tmp_path))
        near = bounded.colours(level)
        assert np.array_equal(near, reference_colours(reference, files["error4"], level, tmp_path))
        assert np.abs(near.astype(int) - exact.astype(int)).max() <= 4, level
    # Morton order: a coarse cell's colour is near the mean of its children's,
    # which holds only when both levels' colours sit beside their own cells.
    voxels, colours = lossless.voxels(), lossless.colours().astype(float)
    parents = lossless.voxels(DEPTH - 1)
    index = {tuple(p): i for i, p in enumerate(parents)}
    sums, counts = np.zeros((len(parents), 3)), np.zeros(len(parents))
    for v, c in zip(voxels >> 1, colours):
        i = index[tuple(v)]
        sums[i] += c
        counts[i] += 1
    assert np.abs(sums / counts[:, None] - lossless.colours(DEPTH - 1)).max() < 48
    assert lossless.colours().std(axis=0).max() > 2  # not one colour everywhere


def test_colours_of_a_file_without_colour_are_an_error(files):
    with pytest.raises(svodag.Error, match="plain.svdag: the file has no colour") as e:
        svodag.open(files["plain"]).colours()
    assert e.value.exit_code == 2


def entries(data):
    """(kind, level, offset, length) of each table entry."""
    count = struct.unpack_from("<I", data, 16)[0]
    return [struct.unpack_from("<IIQQ", data, 80 + 40 * i) for i in range(count)]


@pytest.mark.parametrize(
    "kind, level, at, value, resealed, fault",
    [
        (8, 3, 40, 0x01, False, r"colour level 3.*checksum"),
        (8, 3, 0, 3, True, r"colour level 3: block of 2\^3 values outside"),
        (8, DEPTH, 2, 7, True, rf"colour level {DEPTH}: encoding 1 with error 7 where the directory says"),
        (7, 1, 0, 9, True, r"colour counts of level 1: header names levels 9"),
        (6, 0, 8 + 40, 3, True, r"attribute directory: colour encoding 1 with error 3"),
    ],
)
def test_a_damaged_colour_section_is_an_error_naming_the_fault(
    files, tmp_path, kind, level, at, value, resealed, fault
):
    data = bytearray(open(files["lossless"], "rb").read())
    index = next(i for i, e in enumerate(entries(data)) if e[0] == kind and e[1] == level)
    offset = entries(data)[index][2]
    if resealed:  # a consistent file but for the one fault
        data[offset + at] = value
    else:
        data[offset + at] ^= value
    path = tmp_path / "damaged.svdag"
    path.write_bytes(reseal_section(data, index) if resealed else bytes(data))
    dag = svodag.open(path)
    with pytest.raises(svodag.Error, match=fault) as e:
        dag.colours(2)
    assert str(path) in str(e.value) and e.value.exit_code == 4
    with pytest.raises(svodag.Error, match=fault):  # a full load checks the colour, as svodag verify
        svodag.open(path).load()


def test_a_compact_colour_file_has_the_colours_of_the_plain_file(files, cli, tmp_path):
    """Compact levels with colour (docs/format.md, section 16): the same colours
    of the same voxels, looked up through the references' transforms."""
    for name in ("lossless", "error4"):
        plain = svodag.open(files[name])
        for group in ("8", "48"):
            path = str(tmp_path / f"{name}-{group}.svdag")
            run(cli, "convert", files[name], "-o", path, "--encoding", "compact", "--symmetry", group)
            dag = svodag.open(path)
            assert dag.has_colour and dag.encoding == "compact", (name, group)
            assert dag.colour_error == plain.colour_error
            for level in range(1, DEPTH + 1):
                assert np.array_equal(dag.voxels(level), plain.voxels(level)), (name, group, level)
                assert np.array_equal(dag.colours(level), plain.colours(level)), (name, group, level)
