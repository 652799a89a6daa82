#!/usr/bin/python3
# The viewer page (GET /view/{id}) in Debian's headless Chromium, WebGL2 on
# SwiftShader, driven by Selenium through a proxy that counts the DAG's
# bytes the server sends and holds the stream once they would pass 5 % of
# the file. Checks, against `svodag render` of the same camera:
#   - held there, the page has drawn a whole picture of the levels it got
#     (every pixel the full picture hits is hit: a coarse cube holds its voxels);
#   - released, once every level is in: >= 99 % of the pixels agree on hit or
#     miss and >= 95 % of the pixels both hit agree on every channel within
#     kShadeTolerance of 255;
#   - the index (GET /) shows the DAG's preview, linking to its view;
#   - orbited by a mouse drag, the picture is the CPU's of the orbited
#     camera (the page's URL fragment), by the same measure, and it changed;
#     the up arrow raises the camera by 5 degrees; two fingers apart zoom in;
#   - the save button saves the picture drawn;
#   - a GPU memory budget below the file stops the stream at the deepest
#     level that fits, the page says so, and its picture is whole;
#   - no message in the browser's console;
#   - with a coloured DAG: the page's picture is `svodag render`'s in colour
#     by the same measure, and with colours off (?colours=0, and the
#     Colours button) render's with "colours": false;
#   - with a compact DAG of the same voxels: the page's picture is the
#     plain DAG's, pixel for pixel; so is a compact coloured DAG's in colour;
#   - hostile bytes of the coloured and compact DAGs (a count, a block
#     header, a reference to no node of the level below) stop the page
#     with the fault named.
#   tests/view_test.py BASE_URL SVODAG DAG_FILE DAG_ID WORK_DIR [COLOUR_FILE COLOUR_ID COMPACT_FILE COMPACT_ID
#     [BOUNDED_FILE BOUNDED_ID [COLOUR_COMPACT_ID]]] (BOUNDED: a coloured DAG of bounded error, compared in colour too;
#     COLOUR_COMPACT_ID: COLOUR_FILE converted to the compact encoding)
import ctypes
import ctypes.util
import http.client
import http.server
import json
import math
import os
import re
import subprocess
import sys
import threading
import time
import urllib.parse
import urllib.request

import numpy as np
from PIL import Image
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.keys import Keys

base, svodag, dag_file, dag_id, work = sys.argv[1:6]
colour_file, colour_id, compact_file, compact_id, bounded_file, bounded_id, colour_compact_id = (sys.argv[6:13] + [None] * 7)[:7]
upstream = urllib.parse.urlparse(base)
kSize = 256
kFirstPictureShare = 0.05
kShadeTolerance = 2  # of 255, per channel: 8-bit rounding of float32 against float64 shading
kBackground = np.array([28, 30, 36])  # render/shading.cpp's sky, 8-bit
file_bytes = os.path.getsize(dag_file)


def fail(message):
    print(f"view_test: FAIL: {message}", file=sys.stderr)
    sys.exit(1)


# XXH3-64 from libxxhash (the C library the files are written with), as 16 hex digits.
_xxh3 = ctypes.CDLL(ctypes.util.find_library("xxhash")).XXH3_64bits
_xxh3.restype, _xxh3.argtypes = ctypes.c_uint64, [ctypes.c_char_p, ctypes.c_size_t]


def xxh3_of(data):
    return f"{_xxh3(data, len(data)):016x}"


class Counter:
    lock = threading.Lock()
    dag_bytes = 0  # body bytes of GET /v1/dags/{id} (ranges or whole) sent to the page
    requests = []  # (path, range, bytes)
    holding = False  # a request for the DAG's bytes waits for `release`
    release = threading.Event()


class Hostile:
    # What the proxy does to the page's requests for a hostile case: None
    # (nothing), or a function (path, range, status, headers, body) -> body.
    alter = None
    stall = False  # requests for the DAG's bytes wait for `unstall`
    unstall = threading.Event()


class Proxy(http.server.BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"

    def log_message(self, *args):
        pass

    def do_GET(self):
        self.forward("GET")

    def do_HEAD(self):
        self.forward("HEAD")

    def forward(self, method):
        is_dag = urllib.parse.urlparse(self.path).path == f"/v1/dags/{dag_id}"
        wanted = self.headers.get("Range", "")
        if is_dag and not Counter.release.is_set():
            m = re.fullmatch(r"bytes=(\d+)-(\d+)", wanted)
            length = int(m.group(2)) - int(m.group(1)) + 1 if m else file_bytes
            with Counter.lock:
                over = Counter.dag_bytes + length > kFirstPictureShare * file_bytes
                Counter.holding = over
            if over:
                Counter.release.wait()
        if is_dag and Hostile.stall:
            Hostile.unstall.wait()
        headers = {k: v for k, v in self.headers.items() if k.lower() not in ("host", "connection", "keep-alive")}
        connection = http.client.HTTPConnection(upstream.hostname, upstream.port, timeout=60)
        connection.request(method, self.path, headers=headers)
        response = connection.getresponse()
        body = response.read()
        connection.close()
        if Hostile.alter:
            body = Hostile.alter(urllib.parse.urlparse(self.path).path, wanted, body)
        if is_dag:
            with Counter.lock:
                Counter.dag_bytes += len(body)
                Counter.requests.append((self.path, wanted, len(body)))
        self.send_response_only(response.status)
        for k, v in response.getheaders():
            if k.lower() not in ("connection", "keep-alive", "transfer-encoding", "content-length"):
                self.send_header(k, v)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if method != "HEAD":
            self.wfile.write(body)


proxy = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Proxy)
proxy.daemon_threads = True
proxy.handle_error = lambda request, address: None  # a page that gave up on a held request
threading.Thread(target=proxy.serve_forever, daemon=True).start()
page_base = f"http://127.0.0.1:{proxy.server_address[1]}"

options = webdriver.ChromeOptions()
options.binary_location = "/usr/bin/chromium"
for a in ["--headless=new", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox",
          "--window-size=600,500", "--force-device-scale-factor=1", f"--user-data-dir={work}/chromium"]:
    options.add_argument(a)
options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
downloads = f"{work}/downloads"
os.makedirs(downloads, exist_ok=True)
options.add_experimental_option("prefs", {"download.default_directory": downloads, "download.prompt_for_download": False})
driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)


def state():
    return driver.execute_script("return window.viewerState || null")


def wait_for(what, predicate, seconds=120):
    # Bounded only against a hang: each condition follows from what the page was given.
    deadline = time.time() + seconds
    while time.time() < deadline:
        s = state()
        if s and s.get("error"):
            fail(f"the page says: {s['error']}")
        if s and predicate(s):
            return s
        time.sleep(0.05)
    fail(f"the page never got to {what}: {json.dumps(state())[:600]}")


def canvas():
    # The canvas as the page drew it (preserveDrawingBuffer), read through a 2D canvas.
    data = driver.execute_script(
        "const c = document.getElementById('view'); const t = document.createElement('canvas');"
        "t.width = c.width; t.height = c.height; const g = t.getContext('2d'); g.drawImage(c, 0, 0);"
        "return Array.from(g.getImageData(0, 0, c.width, c.height).data);")
    return np.array(data, dtype=np.int64).reshape(kSize, kSize, 4)[:, :, :3]


def camera_of(fragment):
    values = dict(urllib.parse.parse_qsl(fragment.lstrip("#")))
    return {k: float(values[k]) for k in ("az", "el", "dist", "tx", "ty", "tz", "fov")}


def cpu_picture(camera, name, dag=None, effects=None):
    # camera.js's orbit camera as a scene's position, target and up.
    az, el = math.radians(camera["az"]), math.radians(camera["el"])
    target = [camera["tx"], camera["ty"], camera["tz"]]
    to_camera = [math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)]
    position = [t + c * camera["dist"] for t, c in zip(target, to_camera)]
    scene = {"dag": os.path.abspath(dag or dag_file), "width": kSize, "height": kSize, "lod": 1,
             "camera": {"position": position, "target": target, "up": [0, 1, 0], "fov": camera["fov"]}}
    if effects:
        scene["effects"] = effects
    with open(f"{work}/{name}.json", "w") as f:
        json.dump(scene, f)
    subprocess.run([svodag, "render", f"{work}/{name}.json", "-o", f"{work}/{name}.png"], check=True, capture_output=True)
    return np.asarray(Image.open(f"{work}/{name}.png").convert("RGB")).astype(np.int64)


def hits(picture):
    return np.abs(picture - kBackground).sum(axis=2) > 0


def compare(gpu, cpu, what):
    hit_gpu, hit_cpu = hits(gpu), hits(cpu)
    hit_agree = float((hit_gpu == hit_cpu).mean())
    both = hit_gpu & hit_cpu
    shade_agree = float((np.abs(gpu - cpu).max(axis=2)[both] <= kShadeTolerance).mean()) if both.any() else 0.0
    largest = int(np.abs(gpu - cpu).max(axis=2)[both].max()) if both.any() else 0
    print(f"view_test: {what}: {hit_cpu.mean() * 100:.1f} % of the pixels hit; hit or miss agree on {hit_agree * 100:.2f} %, "
          f"shade within {kShadeTolerance}/255 on {shade_agree * 100:.2f} % (at most {largest}/255 apart)")
    if hit_cpu.mean() < 0.05:
        fail(f"{what}: the CPU picture shows almost nothing; the camera is wrong")
    if hit_agree < 0.99:
        fail(f"{what}: hit or miss agree on {hit_agree * 100:.2f} % of the pixels, not 99 %")
    if shade_agree < 0.95:
        fail(f"{what}: shade agrees on {shade_agree * 100:.2f} % of the pixels, not 95 %")


try:
    # The index: the DAG with its preview, linking to its view.
    driver.get(f"{page_base}/")
    deadline = time.time() + 120
    preview = None
    while time.time() < deadline and not preview:
        preview = driver.execute_script(
            f"const a = document.querySelector('a[href=\"/view/{dag_id}\"]'); const i = a && a.querySelector('img');"
            "return i && i.complete && i.naturalWidth > 0 ? [i.naturalWidth, a.textContent] : null;")
        time.sleep(0.05)
    if not preview:
        fail(f"the index shows no preview linking to /view/{dag_id}")
    print(f"view_test: the index links to /view/{dag_id} with a {preview[0]} pixel wide preview (\"{preview[1]}\")")

    # A camera of its own, not the fit one: the test does not depend on how the page frames.
    meta = json.loads(subprocess.run(["curl", "-sf", f"{base}/v1/dags/{dag_id}/meta"], check=True, capture_output=True).stdout)
    header = meta["header"]
    centre = [o + header["voxel_size"] * (2 ** header["depth"]) / 2 for o in header["origin"]]
    start = {"az": 30, "el": 15, "dist": 2.2 * header["voxel_size"] * 2 ** header["depth"],
             "tx": centre[0], "ty": centre[1], "tz": centre[2], "fov": 30}
    fragment = "#" + "&".join(f"{k}={v!r}" for k, v in start.items())
    driver.get(f"{page_base}/view/{dag_id}?width={kSize}&height={kSize}{fragment}")

    # Held: the page has drawn what it got, at most 5 % of the file.
    # (The page asks for the next level once the last is in the texture, so
    # a request held means every level before it is.)
    def caught_up(s):
        with Counter.lock:
            forwarded = Counter.dag_bytes if Counter.holding else -1
        return (s["bytesLoaded"] == forwarded and s["levelsLoaded"] > 0 and len(s["frames"]) > 0
                and s["frames"][-1]["levels"] == s["levelsLoaded"])
    held = wait_for("the levels before the hold", caught_up)
    coarse = canvas()
    first, count = held["frames"][0], held["levelCount"]
    with Counter.lock:
        sent = Counter.dag_bytes
    print(f"view_test: first picture from {first['levels']} of {count} levels ({first['bytes']} bytes); held at "
          f"{held['levelsLoaded']} levels, {sent} of {file_bytes} bytes ({100 * sent / file_bytes:.2f} %) sent by the server")
    if sent > kFirstPictureShare * file_bytes or first["bytes"] > sent:
        fail(f"the first picture came after {sent} bytes, over 5 % of {file_bytes}")
    if first["levels"] < 1:
        fail("the page drew a picture before any level was in")
    if held["levelsLoaded"] >= count:
        fail("the stream was not held before its last level: the test proves nothing")

    Counter.release.set()
    done = wait_for("every level", lambda s: s["done"] and s["frames"][-1]["levels"] == s["levelCount"])
    if done["budgetStop"]:
        fail(f"the default budget stopped the stream: {done['budgetStop']}")
    full = canvas()
    cpu = cpu_picture(start, "cpu")
    compare(full, cpu, "every level")
    covered = float(hits(coarse)[hits(cpu)].mean())
    print(f"view_test: the first picture covers {covered * 100:.2f} % of the full picture's hits")
    if covered < 0.99:
        fail(f"the first picture covers only {covered * 100:.2f} % of what the full one hits: not a whole picture")

    # Orbit with the mouse: the page's URL then holds the camera it draws.
    view = driver.find_element("id", "view")
    ActionChains(driver).move_to_element(view).click_and_hold().move_by_offset(60, 20).release().perform()
    orbited = wait_for("the orbited picture", lambda s: s["frames"][-1]["camera"] == driver.execute_script("return location.hash")
                       and s["frames"][-1]["camera"] != fragment)
    moved = camera_of(orbited["frames"][-1]["camera"])
    if abs(moved["az"] - start["az"]) < 1:
        fail(f"the drag did not orbit: {moved}")
    after = canvas()
    compare(after, cpu_picture(moved, "orbited"), f"orbited to azimuth {moved['az']:.1f}, elevation {moved['el']:.1f}")
    changed = float((hits(after) != hits(full)).mean())
    if changed < 0.01:
        fail(f"orbiting changed only {changed * 100:.2f} % of the pixels")

    # The save button: the picture as drawn, as a PNG.
    driver.find_element("id", "save").click()
    saved = f"{downloads}/{dag_id}.png"
    deadline = time.time() + 60
    while not os.path.exists(saved) and time.time() < deadline:  # Chromium renames it into place whole
        time.sleep(0.05)
    if not os.path.exists(saved):
        fail("the save button saved no picture")
    if not np.array_equal(np.asarray(Image.open(saved).convert("RGB")).astype(np.int64), after):
        fail("the saved picture is not the one drawn")

    # A key orbits too: up is 5 degrees of elevation.
    ActionChains(driver).send_keys_to_element(view, Keys.ARROW_UP).perform()
    keyed = wait_for("the picture after a key", lambda s: s["frames"][-1]["camera"] == driver.execute_script("return location.hash")
                     and s["frames"][-1]["camera"] != orbited["frames"][-1]["camera"])
    if abs(camera_of(keyed["frames"][-1]["camera"])["el"] - moved["el"] - 5) > 1e-6:
        fail(f"the up arrow did not raise the camera by 5 degrees: {keyed['frames'][-1]['camera']}")

    # Touch: two fingers moving apart zoom in (a pinch), and nothing else.
    rect = driver.execute_script("const r = document.getElementById('view').getBoundingClientRect(); return [r.x, r.y, r.width, r.height];")
    cx, cy = rect[0] + rect[2] / 2, rect[1] + rect[3] / 2
    touch = lambda kind, spread: driver.execute_cdp_cmd("Input.dispatchTouchEvent", {"type": kind, "touchPoints": [] if kind == "touchEnd" else [
        {"x": cx - spread, "y": cy, "id": 1}, {"x": cx + spread, "y": cy, "id": 2}]})
    before = camera_of(driver.execute_script("return location.hash"))
    touch("touchStart", 20)
    for spread in (30, 40, 50):
        touch("touchMove", spread)
    touch("touchEnd", 0)
    pinched = wait_for("the picture after a pinch", lambda s: s["frames"][-1]["camera"] == driver.execute_script("return location.hash")
                       and camera_of(s["frames"][-1]["camera"])["dist"] != before["dist"])
    after_pinch = camera_of(pinched["frames"][-1]["camera"])
    ratio = after_pinch["dist"] / before["dist"]
    if abs(ratio - 0.4) > 1e-6 or abs(after_pinch["az"] - before["az"]) > 1e-6 or abs(after_pinch["el"] - before["el"]) > 1e-6:
        fail(f"a pinch from 40 to 100 pixels should bring the camera 2.5 times nearer and not orbit: {before} -> {after_pinch}")

    # A GPU memory budget that holds the coarse levels only: the stream stops
    # at the deepest level that fits, says so, and the picture is whole.
    driver.get(f"{page_base}/view/{dag_id}?width={kSize}&height={kSize}&budget=0.25{fragment}")
    budgeted = wait_for("the end of a budgeted stream", lambda s: s["done"] and len(s["frames"]) > 0
                        and s["frames"][-1]["levels"] == s["levelsLoaded"])
    print(f"view_test: with a budget of 0.25 MB: {budgeted['levelsLoaded']} of {budgeted['levelCount']} levels; "
          f"\"{budgeted['budgetStop']}\"")
    if not (0 < budgeted["levelsLoaded"] < budgeted["levelCount"]) or "stopped at" not in (budgeted["budgetStop"] or ""):
        fail(f"the budget did not stop the stream: {json.dumps(budgeted)[:400]}")
    shown = driver.find_element("id", "status").text
    if "stopped at" not in shown:
        fail(f"the page does not say the budget stopped it: \"{shown}\"")
    covered = float(hits(canvas())[hits(cpu)].mean())
    if covered < 0.99:
        fail(f"the budgeted picture covers only {covered * 100:.2f} % of the full picture's hits")

    messages = driver.get_log("browser")
    if messages:
        fail("the browser's console says: " + "; ".join(m["message"] for m in messages))
    print(f"view_test: {len(Counter.requests)} requests for the DAG's bytes")

    # A camera in the address that 32-bit floats cannot trace (an eye its
    # target cannot be told apart from, one or a target far past the grid):
    # the page frames the model instead of drawing nothing.
    cameras = [("an eye on its target", {**start, "dist": 1e-300}), ("an eye past 2^40 voxels", {**start, "dist": 1e300}),
               ("a target past 2^40 voxels", {**start, "tx": 1e300})]
    for number, (what, hostile) in enumerate(cameras):
        shared = "#" + "&".join(f"{k}={v!r}" for k, v in hostile.items())
        driver.get(f"{page_base}/view/{dag_id}?width={kSize}&height={kSize}&camera={number}{shared}")
        framed = wait_for(f"the picture of {what}", lambda s: s["done"] and len(s["frames"]) > 0
                          and s["frames"][-1]["levels"] == s["levelCount"])
        shown = float(hits(canvas()).mean())
        print(f"view_test: {what}: drawn from {framed['frames'][-1]['camera']}, {shown * 100:.1f} % of the pixels hit")
        if framed["frames"][-1]["camera"] == shared or shown < 0.05:
            fail(f"{what}: the page drew {shown * 100:.1f} % hits from {framed['frames'][-1]['camera']}")

    # Rays out of steps (24 here, 4096 by default) are magenta, never the
    # background: a picture cut short does not pass for a whole one.
    driver.get(f"{page_base}/view/{dag_id}?width={kSize}&height={kSize}&lod=0&steps=24{fragment}")
    wait_for("the picture with 24 steps a ray", lambda s: s["done"] and len(s["frames"]) > 0 and s["frames"][-1]["levels"] == s["levelCount"])
    short = canvas()
    magenta = (short == [255, 0, 255]).all(axis=2)
    lost = float((~hits(short) & hits(cpu)).mean())
    print(f"view_test: 24 steps a ray: {magenta.mean() * 100:.1f} % of the pixels out of steps, {lost * 100:.2f} % drawn as misses the CPU hits")
    if not magenta.any() or lost > 0:
        fail(f"rays out of steps: {magenta.mean() * 100:.1f} % magenta, {lost * 100:.2f} % hits lost to the background")

    # A canvas asked for past 4096 pixels a side is cut to 4096 (one row
    # here, so the frame stays quick on the software rasteriser); 1e9 x 1e9
    # hung the renderer.
    driver.get(f"{page_base}/view/{dag_id}?width=1e9&height=1{fragment}")
    wait_for("the picture of a canvas 1e9 pixels wide", lambda s: s["done"] and len(s["frames"]) > 0)
    sized = driver.execute_script("const c = document.getElementById('view'); return [c.width, c.height]")
    print(f"view_test: a canvas asked 1e9 x 1 pixels is {sized[0]} x {sized[1]}")
    if sized != [4096, 1]:
        fail(f"a canvas asked 1e9 x 1 pixels came out {sized[0]} x {sized[1]}, not 4096 x 1")
    driver.get(f"{page_base}/view/{dag_id}?width={kSize}&height={kSize}{fragment}")
    wait_for("the picture again", lambda s: s["done"] and len(s["frames"]) > 0 and s["frames"][-1]["levels"] == s["levelCount"])

    # A wheel turned past what a float holds, either way: the view stays one
    # the shader can trace.
    for delta in (1e6, -1e6):
        before = driver.execute_script("return location.hash")
        driver.execute_script(f"document.getElementById('view').dispatchEvent(new WheelEvent('wheel', {{deltaY: {delta}, cancelable: true}}))")
        wheeled = wait_for(f"the picture after a wheel of {delta}", lambda s: s["frames"][-1]["camera"] == driver.execute_script("return location.hash"))
        shown = float(hits(canvas()).mean())
        print(f"view_test: a wheel of {delta:g}: {before} -> {wheeled['frames'][-1]['camera']}, {shown * 100:.1f} % of the pixels hit")
        if shown < 0.05 or "Infinity" in wheeled["frames"][-1]["camera"] or "NaN" in wheeled["frames"][-1]["camera"]:
            fail(f"a wheel of {delta:g} left the camera at {wheeled['frames'][-1]['camera']}, {shown * 100:.1f} % hits")

    # Hostile data: each case ends with the page saying what is wrong, the
    # stream stopped short, no level that failed its check on the GPU.
    def hostile_meta(change, dag=dag_id):
        def alter(path, wanted, body):
            if path != f"/v1/dags/{dag}/meta":
                return body
            m = json.loads(body)
            change(m)
            return json.dumps(m).encode()
        return alter

    def garbled_bytes(dag, at, data):
        # The bytes from file offset `at` of DAG `dag` replaced by `data` in
        # whatever range holds them, and the /meta's XXH3-64 of their section
        # made theirs (a proxy that lies in both), so that what the page
        # finds is the fault of their structure.
        with urllib.request.urlopen(f"{base}/v1/dags/{dag}") as answer:
            garbled = bytearray(answer.read())
        garbled[at:at + len(data)] = data
        def alter(path, wanted, body):
            if path == f"/v1/dags/{dag}/meta":
                m = json.loads(body)
                for s in m["levels"] + [c for a in m.get("attributes", []) for c in a["sections"]]:
                    if s["offset"] <= at < s["offset"] + s["bytes"]:
                        s["xxh3"] = xxh3_of(bytes(garbled[s["offset"]:s["offset"] + s["bytes"]]))
                return json.dumps(m).encode()
            m = re.fullmatch(r"bytes=(\d+)-(\d+)", wanted)
            if path != f"/v1/dags/{dag}" or not m or not int(m.group(1)) <= at <= int(m.group(2)) + 1 - len(data):
                return body
            i = at - int(m.group(1))
            return body[:i] + data + body[i + len(data):]
        return alter

    def garbled_word(level, word, *values):
        # The words from `word` of level `level` replaced by `values`.
        return garbled_bytes(dag_id, meta["levels"][level]["offset"] + 4 * word, b"".join(v.to_bytes(4, "little") for v in values))

    def shift_level(m):
        m["levels"][2]["offset"] = m["levels"][1]["offset"]
    def drop_level(m):
        m["levels"].pop()
    def longer_file(m):
        m["levels"][-1]["bytes"] += 8 * (m["bytes"] // 8 + 1)
    cases = [
        ("a /meta with two levels at one offset", hostile_meta(shift_level), "", "overlaps the section before it"),
        ("a /meta with a level less", hostile_meta(drop_level), "", "levels, its depth"),
        ("a /meta whose last level runs past the file", hostile_meta(longer_file), "", "runs past the file's"),
        ("a reference out of range", garbled_word(1, 1, 0xFFFFFFF0), "", "refers to 4294967280, not a node of level 2"),
        ("a reference into a node", garbled_word(1, 1, 1), "", "refers to 1, not a node of level 2"),
        ("a child mask past 8 bits", garbled_word(2, 0, 0x1FF), "", "is not a node's child mask"),
        ("an empty leaf", garbled_word(meta["header"]["depth"] - 2, 0, 0, 0), "", "leaf 0 is empty"),
        ("a /meta that is no JSON", lambda path, wanted, body: b"<html>" if path.endswith("/meta") else body, "", "the /meta is not JSON"),
        ("a /meta whose sections are no list", hostile_meta(lambda m: m.update(levels={"0": m["levels"][0]})), "",
         "is not an object with a header and a list of sections"),
        ("a /meta with a null section", hostile_meta(lambda m: m["levels"].append(None)), "",
         "is not an object with a header and a list of sections"),
        ("a /meta with a voxel size of 0", hostile_meta(lambda m: m["header"].update(voxel_size=0)), "", "is not three finite numbers"),
        ("a /meta with an origin of two numbers", hostile_meta(lambda m: m["header"].update(origin=[0, 0])), "",
         "is not three finite numbers"),
        ("a /meta of another build (its checksum)", hostile_meta(lambda m: m.update(checksum="0" * len(m["checksum"]))), "",
         "the DAG changed on the server while it streamed"),
        ("a range cut short", lambda path, wanted, body: body[:-100] if wanted and path == f"/v1/dags/{dag_id}" else body, "",
         "the range ended after"),
        ("a server that stalls", None, "&stall=1", "the server sent nothing for 1 s"),
    ]
    def hostile(cases, dag, first):
        for number, (what, alter, extra, expected) in enumerate(cases, first):
            Hostile.alter, Hostile.stall = alter, alter is None
            # A query of its own: the same address again would only move to its fragment.
            driver.get(f"{page_base}/view/{dag}?width={kSize}&height={kSize}&case={number}{extra}{fragment}")
            deadline = time.time() + 120
            while time.time() < deadline and not (state() or {}).get("error"):
                time.sleep(0.05)
            s = state() or {}
            if not s.get("error"):
                fail(f"{what}: the page says nothing: {json.dumps(s)[:400]}")
            shown = driver.find_element("id", "status").text
            if expected not in s["error"] or shown != s["error"] or s["done"]:
                fail(f"{what}: the page says \"{shown}\" ({json.dumps(s)[:300]}), expected \"{expected}\"")
            print(f"view_test: {what}: \"{shown}\" after {s['levelsLoaded']} of {s['levelCount']} levels")
    hostile(cases, dag_id, 0)
    # A server that holds the DAG's bytes (and its 30 s stall far off): the
    # page says what it waits for.
    Hostile.alter, Hostile.stall = None, True
    driver.get(f"{page_base}/view/{dag_id}?width={kSize}&height={kSize}&case=held{fragment}")
    deadline, shown = time.time() + 120, ""
    while time.time() < deadline and "waiting" not in shown:
        time.sleep(0.05)
        shown = driver.find_element("id", "status").text
    if not re.search(r"· waiting for the server: 0\.00 MB of [0-9.]+ MB of DAG levels? 0( \.\. [0-9]+)?$", shown):
        fail(f"a server that holds the ranges: the page says \"{shown}\", not what it waits for")
    print(f"view_test: a server that holds the ranges: \"{shown}\"")
    Hostile.alter, Hostile.stall = None, False
    Hostile.unstall.set()

    def view(dag, camera, extra=""):
        # The page's picture of `dag` from `camera`, every level in.
        shared = "#" + "&".join(f"{k}={v!r}" for k, v in camera.items())
        driver.get(f"{page_base}/view/{dag}?width={kSize}&height={kSize}{extra}{shared}")
        return wait_for(f"every level of {dag}", lambda s: s["done"] and len(s["frames"]) > 0 and s["frames"][-1]["levels"] == s["levelCount"])

    def in_colour(file, dag, effects=None):
        # The coloured DAG's picture is render's in colour; its /meta and the camera.
        m = json.loads(subprocess.run(["curl", "-sf", f"{base}/v1/dags/{dag}/meta"], check=True, capture_output=True).stdout)
        h = m["header"]
        c = [o + h["voxel_size"] * (2 ** h["depth"]) / 2 for o in h["origin"]]
        camera = {"az": 30, "el": 15, "dist": 1.6 * h["voxel_size"] * 2 ** h["depth"], "tx": c[0], "ty": c[1], "tz": c[2], "fov": 30}
        shown = view(dag, camera)
        cpu = cpu_picture(camera, f"colour-{dag}", file, effects)
        compare(canvas(), cpu, f"{dag} in colour")
        if not shown.get("colour") or not shown["frames"][-1].get("colours"):
            fail(f"the coloured DAG is drawn without its colours: {json.dumps(shown)[:300]}")
        return m, camera, cpu

    if bounded_id:
        # Near enough that rays end at voxels, which render shades with
        # smooth normals by default and the page with the face's: face here.
        in_colour(bounded_file, bounded_id, {"normals": "face"})
    if colour_id:
        # The coloured DAG: the page's picture is render's, in colour and without.
        cmeta, cstart, cpu_colour = in_colour(colour_file, colour_id)
        page_colour = canvas()
        ch = cmeta["header"]
        cpu_grey = cpu_picture(cstart, "grey", colour_file, {"colours": False})
        if float((np.abs(cpu_colour - cpu_grey).max(axis=2) > kShadeTolerance).mean()) < 0.05:
            fail("render's coloured and grey pictures hardly differ: the colour comparison proves nothing")
        # The Colours button: grey, render's picture without colours.
        driver.find_element("id", "colours").click()
        wait_for("the picture with colours off", lambda s: not s["frames"][-1]["colours"])
        compare(canvas(), cpu_grey, f"{colour_id} with the Colours button off")
        view(colour_id, cstart, "&colours=0")
        grey = canvas()
        compare(grey, cpu_grey, f"{colour_id} with ?colours=0")

        # Hostile colour bytes: a count, a block header.
        depth = ch["depth"]
        sections = {(s["kind"], s["level"]): s for s in cmeta["attributes"][0]["sections"]}
        with open(colour_file, "rb") as f:
            colour_bytes = f.read()
        counts = sections[("colour-counts", 2)]
        count_at = counts["offset"] + 8 + 8 * ((depth - 3 + 7) // 8)  # level 2's first count
        data = sections[("colour-data", depth)]
        blocks = -(-data["items"] // 2 ** colour_bytes[data["offset"]])
        block_at = data["offset"] + 8 + 8 * (-(-blocks // 8)) + 3  # block 0's red and green widths
        hostile([
            ("a colour count changed", garbled_bytes(colour_id, count_at, bytes([colour_bytes[count_at] ^ 1])), "", "colour counts of level"),
            ("a colour block header's widths changed", garbled_bytes(colour_id, block_at, bytes([colour_bytes[block_at] | 0xcc])), "",
             f"colour level {depth}: block 0: channel"),
        ], colour_id, 100)

    if colour_id and colour_compact_id:
        # The compact coloured head: the plain coloured head's picture, pixel for pixel.
        view(colour_compact_id, cstart)
        shown = state()
        differ = int((canvas() != page_colour).any(axis=2).sum())
        print(f"view_test: {colour_compact_id} (compact, in colour): {differ} pixels differ from the plain coloured DAG's picture")
        if differ or not shown["frames"][-1].get("colours"):
            fail(f"the compact coloured DAG's picture differs from the plain one's in {differ} pixels: {json.dumps(shown)[:300]}")

    if compact_id:
        # The compact DAG of the bunny's voxels: the plain DAG's picture, pixel for pixel.
        view(compact_id, start)
        compact = canvas()
        differ = int((compact != full).any(axis=2).sum())
        print(f"view_test: {compact_id} (compact): {differ} pixels differ from the plain DAG's picture")
        if differ:
            fail(f"the compact DAG's picture differs from the plain one's in {differ} pixels")
        # Its expansion past a budget: the stream stops at the deepest level that fits, and says so
        # (0.4 MB: the compact sizes admit 7 levels of the bunny at 512^3, the expanded ones 6).
        driver.get(f"{page_base}/view/{compact_id}?width={kSize}&height={kSize}&budget=0.4{fragment}")
        budgeted = wait_for("the end of a budgeted compact stream", lambda s: s["done"] and len(s["frames"]) > 0
                            and s["frames"][-1]["levels"] == s["levelsLoaded"])
        print(f"view_test: {compact_id} with a budget of 0.4 MB: \"{budgeted['budgetStop']}\"")
        if not (0 < budgeted["levelsLoaded"] < budgeted["levelCount"]) or "stopped at" not in (budgeted["budgetStop"] or "") \
                or budgeted["gpuBytes"] > 0.4 * 2 ** 20:
            fail(f"the budget did not stop the compact stream: {json.dumps(budgeted)[:400]}")
        # Hostile compact bytes: level 1's first reference made to point at no node of level 2.
        kmeta = json.loads(subprocess.run(["curl", "-sf", f"{base}/v1/dags/{compact_id}/meta"], check=True, capture_output=True).stdout)
        with open(compact_file, "rb") as f:
            compact_bytes = f.read()
        o = kmeta["levels"][1]["offset"]
        # The first stored reference of level 1 with position bits (a layout-1
        # "follows" child stores only its transform, and a narrow code may too).
        tbits, follows = (6 if compact_bytes[o + 3] == 48 else 3), compact_bytes[o + 5] == 1
        width = [0, compact_bytes[o], compact_bytes[o + 1], tbits if follows else compact_bytes[o + 2]]

        def first_wide():
            node = 0
            while 8 + node + 2 <= kmeta["levels"][1]["bytes"]:
                header = compact_bytes[o + 8 + node] | compact_bytes[o + 9 + node] << 8
                bit = 8 * (o + 8 + node) + 16
                for k in range(8):
                    code = (header >> (2 * k)) & 3
                    if code == 0:
                        continue
                    if not (follows and code == 3) and width[code] > tbits:
                        return node, bit, width[code]
                    bit += width[code]
                node = (bit + 7) // 8 - o - 8
            fail("no reference of the compact DAG's level 1 holds a position")

        node, bit, w = first_wide()
        start, end = bit // 8, (bit + w + 7) // 8
        field = int.from_bytes(compact_bytes[start:end], "little")
        ones, transform = ((1 << w) - 1) << (bit % 8), ((1 << tbits) - 1) << (bit % 8)
        field = (field & ~ones) | (ones & ~transform)  # position all ones, transform 0
        hostile([
            ("a compact reference to no node", garbled_bytes(compact_id, start, field.to_bytes(end - start, "little")), "",
             f"level 1 of the DAG: node at byte {node} refers to byte"),
            ("a compact node's empty header", garbled_bytes(compact_id, o + 8, b"\0\0"), "", "level 1 of the DAG: node at byte 0 is empty"),
        ], compact_id, 200)
        Hostile.alter = None
    unexpected = [m["message"] for m in driver.get_log("browser") if "svodag viewer: " not in m["message"]]
    if unexpected:
        fail("the browser's console says: " + "; ".join(unexpected))
    print(f"view_test: ok")
finally:
    driver.quit()
