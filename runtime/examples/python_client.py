#!/usr/bin/env python3
"""A harrier feature-service client in plain Python (standard library only).

Reads the protocol of docs/protocol.md: hello, subscribe, then per-frame corner messages.

    python3 python_client.py --socket /run/harrier/harrier.sock --frames 10
    python3 python_client.py --tcp 127.0.0.1:7878 --token-file /etc/harrier/token --camera 0

Prints one JSON object per frame (camera, seq, corners, ...) and a summary line
{"summary": ...} at the end. Exit status 0 on success, 1 on a protocol or server error.
"""

import argparse
import json
import socket
import struct
import sys

VERSION = 2
CLOCKS = ["none", "realtime", "file", "monotonic", "sequence"]
MAX_MESSAGE = 1 << 20

HELLO, SUBSCRIBE, STATS_REQUEST, BYE, AUTH = 0x01, 0x02, 0x03, 0x04, 0x05
WELCOME, FRAME, STATS, LAGGED, ERROR, SHUTDOWN = 0x81, 0x82, 0x83, 0x84, 0x85, 0x86


class ProtocolError(Exception):
    pass


def read_exact(sock, n):
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


def send(sock, body):
    sock.sendall(struct.pack("<I", len(body)) + body)


def pack_str(s):
    b = s.encode("utf-8")
    return struct.pack("<H", len(b)) + b


class Reader:
    def __init__(self, body):
        self.b, self.i = body, 0

    def take(self, fmt):
        n = struct.calcsize(fmt)
        if self.i + n > len(self.b):
            raise ProtocolError("truncated message")
        v = struct.unpack_from(fmt, self.b, self.i)
        self.i += n
        return v if len(v) > 1 else v[0]

    def str(self):
        n = self.take("<H")
        if self.i + n > len(self.b):
            raise ProtocolError("truncated string")
        s = self.b[self.i:self.i + n].decode("utf-8")
        self.i += n
        return s

    def done(self):
        if self.i != len(self.b):
            raise ProtocolError("trailing bytes")


def recv_message(sock):
    head = read_exact(sock, 4)
    if head is None:
        return None
    (n,) = struct.unpack("<I", head)
    if n == 0 or n > MAX_MESSAGE:
        raise ProtocolError("bad length %d" % n)
    body = read_exact(sock, n)
    if body is None:
        raise ProtocolError("connection closed inside a message")
    r = Reader(body[1:])
    kind = body[0]
    if kind == WELCOME:
        version = r.take("<H")
        server = r.str()
        cams = []
        for _ in range(r.take("<H")):
            cid, w, h = r.take("<III")
            cams.append({"id": cid, "width": w, "height": h, "name": r.str()})
        r.done()
        return {"type": "welcome", "version": version, "server": server, "cameras": cams}
    if kind == FRAME:
        (camera, seq, capture_ns, clock, width, height, threshold, status, outcome, core,
         detected, queued_us, core_us, total_us, n) = r.take("<IQQBHHIHBBIIIII")
        if clock >= len(CLOCKS):
            raise ProtocolError("unknown clock %d" % clock)
        if n * 12 > len(body) - r.i:
            raise ProtocolError("corner count exceeds the message")
        flat = r.take("<%df" % (3 * n)) if n else ()
        if n == 1:
            flat = tuple(flat)
        corners = [list(flat[3 * i:3 * i + 3]) for i in range(n)]
        note = r.str()
        r.done()
        return {"type": "frame", "camera": camera, "seq": seq, "capture_ns": capture_ns,
                "clock": CLOCKS[clock],
                "width": width, "height": height, "threshold": threshold, "status": status,
                "overflow": bool(status & 1),
                "outcome": ["corners", "dropped", "error"][outcome] if outcome < 3 else outcome,
                "core": None if core == 255 else core, "detected": detected,
                "timings_us": {"queued": queued_us, "on_core": core_us, "total": total_us},
                "corners": corners, "note": note}
    if kind == STATS:
        vals = r.take("<7Q")
        cores = []
        for _ in range(r.take("<H")):
            cid, frames, failures, retired = r.take("<HQIB")
            cores.append({"id": cid, "frames": frames, "failures": failures, "retired": bool(retired)})
        r.done()
        keys = ["submitted", "completed", "dropped_queue", "dropped_consumer", "errors",
                "client_dropped", "client_sent"]
        d = dict(zip(keys, vals))
        d.update({"type": "stats", "cores": cores})
        return d
    if kind == LAGGED:
        dropped, total = r.take("<QQ")
        r.done()
        return {"type": "lagged", "dropped": dropped, "total": total}
    if kind == ERROR:
        code = r.take("<H")
        msg = r.str()
        r.done()
        return {"type": "error", "code": code, "message": msg}
    if kind == SHUTDOWN:
        reason = r.str()
        r.done()
        return {"type": "shutdown", "reason": reason}
    raise ProtocolError("unknown message type 0x%02x" % kind)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--socket", help="Unix socket path")
    ap.add_argument("--tcp", help="HOST:PORT")
    ap.add_argument("--token-file", help="TCP: the file of the server's service.tcp_token_file")
    ap.add_argument("--camera", type=int, action="append", default=[],
                    help="camera id (repeat; default: all)")
    ap.add_argument("--frames", type=int, default=0, help="stop after N frames (0: until shutdown)")
    ap.add_argument("--quiet", action="store_true", help="only the summary line")
    a = ap.parse_args()
    if a.socket:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.connect(a.socket)
    elif a.tcp:
        host, port = a.tcp.rsplit(":", 1)
        sock = socket.create_connection((host, int(port)))
    else:
        ap.error("give --socket or --tcp")
    sock.settimeout(30)

    send(sock, bytes([HELLO]) + b"HRRR" + struct.pack("<H", VERSION) + pack_str("python-example"))
    if a.token_file:
        with open(a.token_file, encoding="utf-8") as f:
            send(sock, bytes([AUTH]) + pack_str(f.read().strip()))
    welcome = recv_message(sock)
    if not welcome or welcome["type"] != "welcome":
        print(json.dumps({"error": "no welcome", "got": welcome}), file=sys.stderr)
        return 1
    send(sock, bytes([SUBSCRIBE]) + struct.pack("<H", len(a.camera))
         + b"".join(struct.pack("<I", c) for c in a.camera))

    frames = corners = dropped = lagged = 0
    last_seq = {}
    in_order = True
    stats = None
    shutdown = None
    while True:
        m = recv_message(sock)
        if m is None:
            break
        if m["type"] == "frame":
            if a.frames and frames >= a.frames:
                continue  # waiting for the stats we asked for
            frames += 1
            corners += len(m["corners"])
            dropped += m["outcome"] == "dropped"
            prev = last_seq.get(m["camera"])
            if prev is not None and m["seq"] <= prev:
                in_order = False
            last_seq[m["camera"]] = m["seq"]
            if not a.quiet:
                print(json.dumps(m))
            if a.frames and frames == a.frames:
                send(sock, bytes([STATS_REQUEST]))
        elif m["type"] == "stats":
            stats = m
            if a.frames and frames >= a.frames:
                send(sock, bytes([BYE]))
                break
        elif m["type"] == "lagged":
            lagged = m["total"]
        elif m["type"] == "error":
            print(json.dumps(m), file=sys.stderr)
            if m["code"] != 6:  # 6: a core left the pool (informational)
                return 1
        elif m["type"] == "shutdown":
            shutdown = m["reason"]
            break
    sock.close()
    print(json.dumps({"summary": {"server": welcome["server"], "cameras": welcome["cameras"],
                                  "frames": frames, "corners": corners, "dropped": dropped,
                                  "lagged": lagged,
                                  "in_order": in_order, "shutdown": shutdown, "stats": stats}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
