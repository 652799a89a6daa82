#!/usr/bin/env python3
"""Per-stage wall and CPU seconds of one `svodag build`, from its own
progress lines: the build runs with --progress json, and at each
stage_begin / stage_end line this reads the process's user + system time
(/proc/PID/stat, clock ticks) and the wall clock. Prints one JSON object.

  bench/compact/stage_split.py SVODAG [BUILD ARGS...]
(LD_LIBRARY_PATH and the rest of the environment pass through.)
"""
import json
import os
import resource
import subprocess
import sys
import time

TICK = os.sysconf("SC_CLK_TCK")


def cpu_of(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK  # utime, stime


def main():
    args = sys.argv[1:] + ["--progress", "json"]
    start = time.monotonic()
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    stages, open_stage, last = [], None, (0.0, 0.0)
    for line in proc.stderr:
        try:
            event = json.loads(line)
        except ValueError:
            sys.stderr.write(line)
            continue
        kind = event.get("event")
        if kind not in ("stage_begin", "stage_end", "done"):
            continue
        try:
            now = (time.monotonic() - start, cpu_of(proc.pid))
        except OSError:
            now = (time.monotonic() - start, last[1])
        if kind == "stage_begin":
            if open_stage is None:  # the time before: the scan and what the stages do not name
                stages.append({"stage": "(before " + event["stage"] + ")",
                               "wall_s": now[0] - last[0], "cpu_s": now[1] - last[1]})
            open_stage, last = event["stage"], now
        elif kind == "stage_end" and open_stage is not None:
            stages.append({"stage": open_stage, "wall_s": now[0] - last[0], "cpu_s": now[1] - last[1]})
            open_stage, last = None, now
    proc.wait()
    wall = time.monotonic() - start
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    total_cpu = ru.ru_utime + ru.ru_stime
    stages.append({"stage": "(after)", "wall_s": wall - last[0], "cpu_s": total_cpu - last[1]})
    print(json.dumps({"rc": proc.returncode, "wall_s": wall, "cpu_s": total_cpu,
                      "peak_rss_mb": ru.ru_maxrss / 1024, "stages": stages}))
    sys.exit(proc.returncode)


if __name__ == "__main__":
    main()
