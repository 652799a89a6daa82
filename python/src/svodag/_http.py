"""A .svdag over HTTP(S), read by range requests (svodag-serve answers them)."""

from __future__ import annotations

import http.client
import json
import re
import socket
import threading
import time
import urllib.error
import urllib.parse
import urllib.request

from ._errors import IO, USAGE, error

# At most 19 digits: every such number fits the reader's u64 (and int() of a
# longer one is refused by Python itself, past 4300 digits).
_CONTENT_RANGE = re.compile(r"bytes (?:(\d{1,19})-(\d{1,19})|\*)/(\d{1,19})")


class _Deadline:
    """Shuts down every socket of one request when its time is up.

    urllib's timeout bounds each socket read alone, and http.client reads the
    status line and headers itself: a server that sends them a byte at a
    time would hold the request for hours. Shut down, the read ends at once.
    """

    def __init__(self, seconds: float):
        self.expired = False
        self._sockets = []
        self._lock = threading.Lock()
        self._timer = threading.Timer(seconds, self._expire)
        self._timer.daemon = True
        self._timer.start()

    def _expire(self):
        with self._lock:
            self.expired = True
            for sock in self._sockets:
                try:
                    sock.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass

    def cancel(self):
        self._timer.cancel()

    def connection(self, base):
        """An http.client connection class whose sockets this deadline shuts down."""
        deadline = self

        class Connection(base):
            def connect(self):
                super().connect()
                with deadline._lock:
                    deadline._sockets.append(self.sock)
                    if deadline.expired:
                        self.sock.shutdown(socket.SHUT_RDWR)

        return Connection

    def opener(self):
        deadline = self

        class Http(urllib.request.HTTPHandler):
            def http_open(self, req):
                return self.do_open(deadline.connection(http.client.HTTPConnection), req)

        class Https(urllib.request.HTTPSHandler):
            def https_open(self, req):
                return self.do_open(deadline.connection(http.client.HTTPSConnection), req, context=self._context)

        return urllib.request.build_opener(Http, Https, _HttpRedirects)


def _reason_given(answer) -> str:
    """The server's own reason for an error answer, as svodag-serve gives it
    ({"error": "..."}, naming the file and the fault), from its first 4 KiB."""
    try:
        why = json.loads(answer.read(4096)).get("error")
    except Exception:  # no body, not JSON, not an object: HTTP's reason alone
        return ""
    return f": {why}" if isinstance(why, str) else ""


class _HttpRedirects(urllib.request.HTTPRedirectHandler):
    """Follows redirects to http(s) only: urllib's own also follows ftp://."""

    def redirect_request(self, req, fp, code, msg, headers, newurl):
        if urllib.parse.urlsplit(newurl).scheme not in ("http", "https"):
            raise urllib.error.HTTPError(newurl, code, f"Redirection to url '{newurl}' is not allowed", headers, fp)
        return super().redirect_request(req, fp, code, msg, headers, newurl)


class HttpRanges:
    """The file at ``url``: its size, and fetch(offset, length) -> bytes.

    Every answer must be a 206 with the range asked for, and carry the ETag
    (or Last-Modified) of the first: a file that changes on the server while
    it is read is an Error, never a mix of two files.
    """

    def __init__(self, url: str, timeout: float = 60.0):
        self.url = url
        try:
            self.timeout = float(timeout)
        except (TypeError, ValueError):
            self.timeout = float("nan")
        # Up to about 31 years: the timer and socket take no more than 292.
        if not 0 < self.timeout <= 1e9:
            raise error(f"{url}: timeout {timeout!r}: want a number of seconds in (0, 1e9]", USAGE)
        self.bytes_fetched = 0
        self.requests = 0
        self._identity = None
        # The header's 80 bytes learn the size too (Content-Range); kept for
        # the reader's first read.
        self._first = b""
        self.size = 0
        body, total = self._get(0, 80, first=True)
        self._first, self.size = body, total

    def fetch(self, offset: int, length: int) -> bytes:
        if offset == 0 and length <= len(self._first):
            return self._first[:length]
        return self._get(offset, length)[0]

    def _get(self, offset: int, length: int, first: bool = False):
        asked = f"{offset}-{offset + length - 1}"
        deadline = time.monotonic() + self.timeout
        watch = _Deadline(self.timeout)
        try:
            return self._answer(offset, length, first, asked, deadline, watch)
        except Exception:
            if watch.expired:  # whatever the shut-down socket made of it: the time ran out
                raise error(f"{self.url}: asked for bytes {asked}: no answer within {self.timeout:g} s", IO) from None
            raise
        finally:
            watch.cancel()

    def _answer(self, offset: int, length: int, first: bool, asked: str, deadline: float, watch: _Deadline):
        try:
            request = urllib.request.Request(self.url, headers={"Range": f"bytes={offset}-{offset + length - 1}"})
            with watch.opener().open(request, timeout=self.timeout) as answer:
                status, headers = answer.status, answer.headers
                if status != 206:  # refused before its body (the whole file, for a 200) is read
                    raise error(f"{self.url}: the server answered {status} to a range request (it must support ranges)", IO)
                body = self._read(answer, length + 1, deadline, asked)
        except urllib.error.HTTPError as e:
            if first and e.code == 416:  # a file shorter than the header
                m = _CONTENT_RANGE.fullmatch(e.headers.get("Content-Range", "") or "")
                if m and int(m.group(3)) < length:
                    size = int(m.group(3))
                    self._identity = e.headers.get("ETag") or e.headers.get("Last-Modified")
                    return (self._get(0, size)[0] if size else b""), size
            raise error(f"{self.url}: HTTP {e.code} {e.reason}{_reason_given(e)}", IO) from None
        except (ValueError, OverflowError) as e:  # a URL (or a redirect's) urllib cannot parse or reach
            raise error(f"{self.url}: {e}", IO) from None
        except (urllib.error.URLError, OSError, http.client.HTTPException) as e:
            if isinstance(getattr(e, "reason", e), (socket.timeout, TimeoutError)):
                raise error(f"{self.url}: asked for bytes {asked}: no answer within {self.timeout:g} s", IO) from None
            raise error(f"{self.url}: {getattr(e, 'reason', e)}", IO) from None
        self.requests += 1
        self.bytes_fetched += len(body)
        m = _CONTENT_RANGE.fullmatch(headers.get("Content-Range", ""))
        if not m or m.group(1) is None:
            raise error(f"{self.url}: a range answer without a valid Content-Range", IO)
        start, end, total = int(m.group(1)), int(m.group(2)), int(m.group(3))
        identity = headers.get("ETag") or headers.get("Last-Modified")
        if first:
            self._identity = identity
        elif identity != self._identity or total != self.size:
            raise error(f"{self.url}: the file changed on the server while being read", IO)
        if start != offset or end < start or (end - start + 1 != length and end + 1 != total):
            raise error(f"{self.url}: asked for bytes {asked}, got {start}-{end}", IO)
        if len(body) > end - start + 1:
            raise error(f"{self.url}: asked for bytes {asked}, the answer holds more than the {end - start + 1} bytes of its range", IO)
        if len(body) < end - start + 1:
            raise error(f"{self.url}: asked for bytes {asked}, the answer ended after {len(body)} of {end - start + 1}", IO)
        return body, total

    def _read(self, answer, limit: int, deadline: float, asked: str) -> bytes:
        """At most ``limit`` bytes of the body, by pieces, within the deadline:
        no more than asked for is held, whatever the server sends, and a
        server that trickles is stopped as one that stalls."""
        pieces, held = [], 0
        while held < limit:
            if time.monotonic() > deadline:
                raise error(f"{self.url}: asked for bytes {asked}: no answer within {self.timeout:g} s", IO)
            piece = answer.read1(min(limit - held, 1 << 20))
            if not piece:
                break
            pieces.append(piece)
            held += len(piece)
        return b"".join(pieces)
