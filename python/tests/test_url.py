"""svodag.open on http:// URLs, against a live svodag-serve: range requests
that fetch only the levels asked for, of a plain file, a compact one and
one with colour (its colour sections lie between the levels)."""

import os
import re
import shutil
import subprocess

import numpy as np
import pytest

import svodag
from conftest import meshes, run, serving


@pytest.fixture(scope="module")
def server(cli, serve, built, tmp_path_factory):
    root = tmp_path_factory.mktemp("dags")
    shutil.copy(built(meshes()[0], 10), root / "bunny.svdag")
    # The same voxels as a compact (version-2) file, read in place.
    run(cli, "convert", str(root / "bunny.svdag"), "-o", str(root / "bunny-compact.svdag"), "--encoding", "compact")
    avocado = os.path.join(os.environ["SVODAG_SOURCE_DIR"], "data", "colour", "avocado", "Avocado_lite.obj")
    run(cli, "build", avocado, "-o", str(root / "avocado.svdag"), "--depth", "9", "--progress", "none")
    with serving(serve, root) as base:
        yield base, root


@pytest.mark.parametrize("id", ["bunny", "bunny-compact", "avocado"])
def test_a_coarse_level_fetches_only_its_prefix(server, id):
    base, root = server
    local = svodag.open(root / ("avocado.svdag" if id == "avocado" else "bunny.svdag"))
    dag = svodag.open(f"{base}/v1/dags/{id}")
    assert dag.encoding == ("compact" if id == "bunny-compact" else "plain")
    assert dag.has_colour == (id == "avocado")
    assert dag.depth == local.depth and dag.voxel_count == local.voxel_count
    assert dag.metadata == local.metadata
    if id != "bunny-compact":
        assert dag.nodes_per_level == local.nodes_per_level
    opened = dag.bytes_fetched  # header, table, metadata
    coarse = dag.voxels(5)
    assert np.array_equal(coarse, local.voxels(5))
    assert dag.bytes_fetched < dag.file_bytes / 10
    assert dag.bytes_fetched <= opened + dag._native.prefix_bytes(5) + 8
    assert np.array_equal(dag.voxels(), local.voxels())  # then the rest, once
    assert dag.bytes_fetched <= dag.file_bytes + opened
    if id == "avocado":
        assert np.array_equal(dag.colours(5), local.colours(5)) and dag.colour_error == 0
        assert dag.bytes_fetched <= dag.file_bytes + opened
    origins, directions = [[-1.0, -1.0, -1.0]] * 3, [[1.0, 1.1, 0.9], [1.0, 0.8, 1.0], [0.7, 1.0, 1.0]]
    assert np.array_equal(dag.raycast(origins, directions).distance, local.raycast(origins, directions).distance)


def test_a_missing_dag_is_an_error(server):
    base, _ = server
    with pytest.raises(svodag.Error, match=r"/v1/dags/nothing: HTTP 404") as e:
        svodag.open(f"{base}/v1/dags/nothing")
    assert e.value.exit_code == 5


def test_a_file_the_server_refuses_is_an_error_with_its_reason(server):
    """svodag-serve names the file and the fault in its answer: so does the Error."""
    base, root = server
    data = bytearray((root / "avocado.svdag").read_bytes())
    count = int.from_bytes(data[16:20], "little")
    kind = 80 + 40 * next(i for i in range(count) if data[80 + 40 * i] == 8)  # a colour level's entry
    data[kind] = 3
    (root / "damaged.svdag").write_bytes(bytes(data))
    with pytest.raises(svodag.Error, match=r"/v1/dags/damaged: HTTP 500 .*: the DAG damaged is not valid: "
                       r"damaged\.svdag: section table: checksum mismatch") as e:
        svodag.open(f"{base}/v1/dags/damaged")
    assert e.value.exit_code == 5


def test_a_file_replaced_while_read_is_an_error(server, built):
    base, root = server
    shutil.copy(built(meshes()[0], 9), root / "other.svdag")
    dag = svodag.open(f"{base}/v1/dags/other")
    shutil.copy(built(meshes()[0], 8), root / "tmp.svdag")
    os.replace(root / "tmp.svdag", root / "other.svdag")
    with pytest.raises(svodag.Error, match="/v1/dags/other: the file changed on the server while being read"):
        dag.voxels()


def test_a_server_without_ranges_is_refused_not_downloaded(built, tmp_path):
    import functools
    import http.server
    import threading

    shutil.copy(built(meshes()[0], 8), tmp_path / "b.svdag")
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(tmp_path))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)  # answers 200 to a range request
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    try:
        url = f"http://127.0.0.1:{httpd.server_address[1]}/b.svdag"
        with pytest.raises(svodag.Error, match="answered 200 to a range request") as e:
            svodag.open(url)
        assert e.value.exit_code == 5
    finally:
        httpd.shutdown()
