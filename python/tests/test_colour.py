"""Colour files (docs/format.md, section 16): the levels found through the
colour sections between them, the colours of each level in the order of its
voxels, equal to the C++ decode, and damaged colour sections refused."""

import resource
import struct

import numpy as np
import pytest

import svodag
from conftest import run, tool
from test_hostile import reseal_section, write_svdag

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


def one_colour_level(cells, rgb):
    """Colour data (kind 8) of `cells` values all `rgb`, lossless, as the writer
    codes them: blocks of widths 0 (36 bits each), of the size with the fewest bytes."""
    def size(b):
        blocks = -(-cells // (1 << b))
        return 8 * -(-blocks // 8) + -(-36 * blocks // 8), blocks
    b = min(range(4, 8), key=lambda b: (size(b)[0], b))
    blocks = size(b)[1]
    offsets = b"".join(struct.pack("<Q", 36 * 8 * g) for g in range(-(-blocks // 8)))
    pair = (int.from_bytes(bytes(rgb), "little") * (1 + (1 << 36))).to_bytes(9, "little")  # two blocks
    stream = bytearray((pair * (-(-blocks // 2)))[: -(-36 * blocks // 8)])
    if blocks % 2:
        stream[-1] &= 0x0F  # the bits after the last block are zero
    return bytes([b, 1, 0, 0, 0, 0, 0, 0]) + offsets + bytes(stream)


def full_cube_of_one_colour(path, depth, rgb):
    """Every voxel of a 2^depth grid, each cell of every level `rgb`: a DAG of
    one node per level, and 8^k values per colour level in a few bytes each."""
    directory = struct.pack("<II", 1, 0) + b"colour".ljust(32, b"\0") + struct.pack("<III", 1, 1, 0) + bytes(20)
    sections = [(6, 0, 1, directory)]
    for l in range(depth - 1):
        if l < depth - 2:
            sections.append((1, l, 1, struct.pack("<9I", 0xFF, *[0] * 8)))
        else:
            sections.append((2, l, 1, struct.pack("<Q", (1 << 64) - 1)))
        if 1 <= l <= depth - 3:  # counts of levels l+2 .. depth below the one node: 8^(k-l)
            counts = [8 ** (k - l) for k in range(l + 2, depth + 1)]
            widths = [c.bit_length() for c in counts]
            bits = sum(c << sum(widths[:i]) for i, c in enumerate(counts))
            header = struct.pack("<II", l + 2, len(counts)) + bytes(widths).ljust(-(-len(counts) // 8) * 8, b"\0")
            sections.append((7, l, 1, header + bits.to_bytes(-(-sum(widths) // 8), "little")))
        for k in range(0 if l == 0 else l + 1, (depth if l == depth - 2 else l + 1) + 1):
            sections.append((8, k, 8**k, one_colour_level(8**k, rgb)))
    sections.append((3, 0, 2, b"{}"))
    return write_svdag(path, 2, depth, 8**depth, sections)


def test_a_level_of_one_colour_is_validated_in_the_time_of_its_bytes(cli, tmp_path):
    """2^27 voxels of one colour take 6.6 MB: validating them costs what
    those bytes hold (36 bits a block), not a step per cell the file claims."""
    path = full_cube_of_one_colour(tmp_path / "one-colour.svdag", 9, (200, 100, 50))
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
    run(cli, "verify", path)
    # CPU time, which a loaded machine does not stretch: 0.1 s, and 2.5 s with a step per cell.
    assert resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - before < 1
    dag = svodag.open(path)
    dag.load()  # the same checks
    assert dag.colour_error == 0 and dag.voxel_count == 1 << 27
    assert np.array_equal(np.unique(dag.colours(6), axis=0), [[200, 100, 50]])


def test_colours_past_the_memory_left_are_refused_before_they_are_listed(tmp_path):
    """6.6 MB of one colour claim 2^27 cells, 400 MB as rows: under a ulimit
    of 64 MB more, colours() says so (it raised MemoryError from bad_alloc)."""
    import subprocess
    import sys

    path = full_cube_of_one_colour(tmp_path / "one-colour.svdag", 9, (200, 100, 50))
    script = f"""
import resource, svodag
dag = svodag.open({str(path)!r})
dag.load()
assert dag.colour_error == 0
assert len(dag.colours(5)) == 8 ** 5
pages = int(open("/proc/self/statm").read().split()[0])
limit = pages * resource.getpagesize() + (64 << 20)
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
try:
    dag.colours(9)
except svodag.Error as e:
    print("refused:", e)
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "refused:" in out.stdout and "colours: level 9 holds 134217728 cells" in out.stdout, out.stdout
