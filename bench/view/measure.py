#!/usr/bin/python3
# One viewer page load in headless Chromium (WebGL2 on SwiftShader, the CPU),
# optionally with the network throttled by the browser; prints one JSON line:
# when the first picture and the full resolution were drawn (ms from the
# navigation's start, when the page hands the frame to the GPU: with FRAMES
# 0 nothing waits for the GPU, so the stream goes at the network's pace),
# when each level was in, and with FRAMES > 0 the median frame time of that
# many redraws after orbiting by keys (timing=1: each frame waited for).
#   bench/view/measure.py URL_OF_VIEW WIDTH HEIGHT MBIT_PER_S|0 FRAMES [SCREENSHOT.png]
import json
import statistics
import sys
import time

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.keys import Keys

url, width, height, mbit, redraws = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
screenshot = sys.argv[6] if len(sys.argv) > 6 else None
options = webdriver.ChromeOptions()
options.binary_location = "/usr/bin/chromium"
for a in ["--headless=new", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox",
          f"--window-size={width + 40},{height + 140}", "--force-device-scale-factor=1"]:
    options.add_argument(a)
driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
try:
    if mbit > 0:
        driver.set_network_conditions(offline=False, latency=2, download_throughput=int(mbit * 1e6 / 8),
                                      upload_throughput=int(mbit * 1e6 / 8))
    timing = "&timing=1" if redraws > 0 else ""
    driver.get(f"{url}{'&' if '?' in url else '?'}width={width}&height={height}{timing}")

    def state():
        return driver.execute_script("return window.viewerState")

    deadline = time.time() + 600
    while time.time() < deadline:
        s = state()
        if s["error"]:
            raise SystemExit(f"bench/view: the page says: {s['error']}")
        if s["done"] and s["frames"] and s["frames"][-1]["levels"] == s["levelsLoaded"]:
            break
        time.sleep(0.05)
    first = s["frames"][0]
    full = next(f for f in s["frames"] if f["levels"] == s["levelsLoaded"])
    if screenshot:
        driver.save_screenshot(screenshot)
    times = []
    canvas = driver.find_element("id", "view")
    for _ in range(redraws):
        before = len(state()["frames"])
        ActionChains(driver).send_keys_to_element(canvas, Keys.ARROW_RIGHT).perform()
        while len(state()["frames"]) == before:
            time.sleep(0.01)
        times.append(state()["frames"][-1]["ms"])
    print(json.dumps({
        "first_ms": round(first["at"]), "first_levels": first["levels"], "first_bytes": first["bytes"],
        "full_ms": round(full["at"]), "all_in_ms": round(s["arrivals"][-1]["at"]),
        "levels": s["levelsLoaded"], "level_count": s["levelCount"],
        "bytes": s["bytesLoaded"], "budget_stop": s["budgetStop"],
        "arrivals": [{"level": a["level"], "bytes": a["bytes"], "at": round(a["at"])} for a in s["arrivals"]],
        "frame_ms": round(statistics.median(times), 1) if times else None,
    }))
finally:
    driver.quit()
