#!/usr/bin/env python3
"""Lying clients on svodag-serve's upload path, on raw sockets (docs/robustness.md,
"Attack svc"): Content-Lengths past 2^64, signed, hex or listed; Expect without
a body; chunk sizes past 2^64 and 2^63; a 20 kB chunk extension and trailer;
chunked twice; chunked in HTTP/1.0; no length. Prints each status line.
    bench/attack/svc/raw_requests.py PORT   (a server with --token-file holding "tok")"""
import socket, sys, time
port=int(sys.argv[1])
def send(name, data, wait=3):
    s=socket.create_connection(('127.0.0.1',port)); s.settimeout(wait)
    s.sendall(data); out=b''
    try:
        while True:
            b=s.recv(65536)
            if not b: break
            out+=b
    except socket.timeout: out+=b'<timeout>'
    s.close()
    first=out.split(b'\r\n')[0]; body=out.split(b'\r\n\r\n',1)[-1][:150]
    print(name, '->', first, body)
H=b'POST /v1/builds?format=off&depth=6 HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer tok\r\n'
send('cl 2^64-1', H+b'Content-Length: 18446744073709551615\r\n\r\nabc')
send('cl 2^64', H+b'Content-Length: 18446744073709551616\r\n\r\nabc')
send('cl -1', H+b'Content-Length: -1\r\n\r\nabc')
send('cl +5', H+b'Content-Length: +5\r\n\r\nabcde')
send('cl 0x10', H+b'Content-Length: 0x10\r\n\r\nabc')
send('cl 5,5', H+b'Content-Length: 5, 5\r\n\r\nabcde')
send('expect no body', H+b'Content-Length: 1000\r\nExpect: 100-continue\r\n\r\n', 2)
send('expect bogus', H+b'Content-Length: 5\r\nExpect: 200-ok\r\n\r\nabcde')
send('chunk overflow', H+b'Transfer-Encoding: chunked\r\n\r\nfffffffffffffffffff\r\nabc\r\n0\r\n\r\n')
send('chunk 2^63', H+b'Transfer-Encoding: chunked\r\n\r\n8000000000000000\r\nabc\r\n0\r\n\r\n')
send('chunk neg', H+b'Transfer-Encoding: chunked\r\n\r\n-5\r\nabc\r\n0\r\n\r\n')
send('chunk ext 20k', H+b'Transfer-Encoding: chunked\r\n\r\n3;'+b'a'*20000+b'\r\nabc\r\n0\r\n\r\n')
send('trailer 20k', H+b'Transfer-Encoding: chunked\r\n\r\n3\r\nabc\r\n0\r\nX-T: '+b'a'*20000+b'\r\n\r\n')
send('chunked te twice', H+b'Transfer-Encoding: chunked\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n')
send('te chunked,chunked', H+b'Transfer-Encoding: chunked, chunked\r\n\r\n0\r\n\r\n')
send('http/1.0 chunked', H.replace(b'HTTP/1.1',b'HTTP/1.0')+b'Transfer-Encoding: chunked\r\n\r\n3\r\nabc\r\n0\r\n\r\n')
send('no length', H+b'\r\n', 2)
