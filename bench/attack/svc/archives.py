#!/usr/bin/env python3
"""Hostile and odd archives of a textured OBJ for svodag-serve's upload path
(docs/robustness.md, "Attack svc"): UTF-8 and non-UTF-8 member names, zip
symlinks, members named like the server's own folders, 100k members, a
member twice in two cases, a file and a folder of one name, pax and GNU tar
tricks (`..` in a pax path, a hard link, a pax linkpath on a regular file,
a lying size, 999 pax records of 1 MB gzipped).
    bench/attack/svc/archives.py AVOCADO_DIR OUT_DIR
then each through `curl --data-binary @F "$U/v1/builds?format=zip|tar&depth=5"`."""
import io, os, stat, sys, tarfile, zipfile

src, out = sys.argv[1], sys.argv[2]
read = lambda n: open(os.path.join(src, n), "rb").read()
obj, mtl, png = read("Avocado_lite.obj"), read("Avocado_lite.mtl"), read("Avocado_baseColor_1024.png")
at = lambda n: os.path.join(out, n)


def z(name, members):
    with zipfile.ZipFile(at(name), "w") as f:
        for n, d, *mode in members:
            info = zipfile.ZipInfo(n)
            if mode:
                info.external_attr, info.create_system = mode[0] << 16, 3
            f.writestr(info, d)


def t(name, members, fmt=tarfile.PAX_FORMAT):
    with tarfile.open(at(name), "w", format=fmt, encoding="utf-8", errors="surrogateescape") as f:
        for info, d in members:
            f.addfile(info, io.BytesIO(d) if d is not None else None)


def ti(n, d=b"", typ=tarfile.REGTYPE, link=""):
    info = tarfile.TarInfo(n)
    info.size, info.type, info.linkname = len(d) if typ == tarfile.REGTYPE else 0, typ, link
    return info


o8 = obj.replace(b"mtllib Avocado_lite.mtl", "mtllib café.mtl".encode())
m8 = mtl.replace(b"Avocado_baseColor_1024.png", "tëxture ü.png".encode())
utf8 = [("avö.obj", o8), ("café.mtl", m8), ("tëxture ü.png", png)]
z("utf8.zip", utf8)
t("utf8.tar", [(ti(n, d), d) for n, d in utf8])
t("utf8gnu.tar", [(ti(n, d), d) for n, d in utf8], tarfile.GNU_FORMAT)
ob = obj.replace(b"mtllib Avocado_lite.mtl", b"mtllib a\xff.mtl")
t("notutf8.tar", [(ti("av\udcff.obj", ob), ob), (ti("a\udcff.mtl", mtl), mtl)], tarfile.GNU_FORMAT)
t("notutf8-two.tar", [(ti("x\udcff.obj", ob), ob), (ti("b.obj", ob), ob)], tarfile.GNU_FORMAT)
z("zip-symlink.zip", [("Avocado_lite.obj", obj), ("Avocado_lite.mtl", b"/etc/passwd", stat.S_IFLNK | 0o777)])
z("cache-names.zip", [("Avocado_lite.obj", obj), ("Avocado_lite.mtl", mtl), ("Avocado_baseColor_1024.png", png),
                      (".svodag-serve/jobs.db", b"x"), (".work/x", b"y"), (".uploads/upload-AAAA.d/z", b"z"),
                      ("..svdag", b"q"), (".rendering-1.png", b"r")])
z("members-100k.zip", [("a.obj", obj)] + [("d/%d" % i, b"") for i in range(100000)])
z("two-cases.zip", [("a.obj", obj), ("A.OBJ", obj)])
z("file-and-folder.zip", [("x/a.obj", obj), ("x/a.obj/", b"")])
t("pax-dotdot.tar", [(ti("a.obj", obj), obj), (ti("ok/../../etc/x", b"1"), b"1")])
t("hardlink.tar", [(ti("a.obj", obj), obj), (ti("h", b"", tarfile.LNKTYPE, "a.obj"), None)])
t("hardlink-empty.tar", [(ti("a.obj", obj), obj), (ti("h", b"", tarfile.LNKTYPE, ""), None)])
x = ti("p.mtl", mtl)
x.pax_headers = {"linkpath": "/etc/passwd"}
t("pax-linkpath.tar", [(ti("a.obj", obj), obj), (x, mtl)])
with open(at("lying-size.tar"), "wb") as f:
    x = ti("a.obj", obj)
    x.size = 10**12
    f.write(x.tobuf(tarfile.GNU_FORMAT) + obj[:5000])
# 999 members, each after a pax record of about 1 MB: 1 MB gzipped, 1 GB inflated.
import gzip

body = b" comment=" + b"a" * (1000 * 1000 - 40) + b"\n"
record = next(str(n).encode() + body for n in range(len(body) + 5, len(body) + 12)
              if len(str(n).encode() + body) == n)
with gzip.open(at("pax-many.tar.gz"), "wb", compresslevel=9) as g:
    for i in range(999):
        info = ti("PaxHeaders/%d" % i, record)
        info.type = b"x"
        g.write(info.tobuf(tarfile.USTAR_FORMAT) + record + b"\0" * (-len(record) % 512))
        data = obj if i == 0 else b""
        g.write(ti("a.obj" if i == 0 else "f%d" % i, data).tobuf(tarfile.USTAR_FORMAT))
        g.write(data + b"\0" * (-len(data) % 512))
    g.write(b"\0" * 1024)
