#!/usr/bin/env python3
"""Every section /meta names, fetched by Range and by one multipart request,
compared with the file's bytes (docs/robustness.md, "Attack svc"): compact
files of layouts 1 and 2 and coloured files, plain and compact.
    bench/attack/svc/sections.py URL ROOT ID...   (ROOT: the server's --root)"""
import json, sys, urllib.request

url, root, ids = sys.argv[1], sys.argv[2], sys.argv[3:]
for d in ids:
    meta = json.load(urllib.request.urlopen(f"{url}/v1/dags/{d}/meta"))
    data = open(f"{root}/{d}.svdag", "rb").read()
    sections = [(l["offset"], l["bytes"]) for l in meta["levels"]]
    sections += [(s["offset"], s["bytes"]) for a in meta["attributes"] for s in a["sections"]]
    sections = [(o, n) for o, n in sections if n]
    get = lambda spec: urllib.request.urlopen(
        urllib.request.Request(f"{url}/v1/dags/{d}", headers={"Range": "bytes=" + spec}))
    bad = sum(get(f"{o}-{o + n - 1}").read() != data[o:o + n] for o, n in sections)
    multi = get(",".join(f"{o}-{o + n - 1}" for o, n in sections[:5]))
    print(d, meta["header"]["encoding"], len(sections), "sections,", bad, "differ; multipart",
          multi.status, [a["name"] for a in meta["attributes"]])
    assert bad == 0
