"""Sends one datagram to each PORT of HOST and reports, as JSON, which were refused (ICMP
port unreachable: no socket took it) and which were not (a socket took it, or a filter
dropped it). Used from the laptop's side of tests/lan.rs."""
import json
import socket
import sys

host, ports = sys.argv[1], [int(p) for p in sys.argv[2:]]
report = {}
for port in ports:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect((host, port))
        s.settimeout(0.5)
        try:
            s.send(b"RTPS\x02\x03\x01\x0f" + bytes(12))  # an RTPS header, nothing after it
            s.recv(64)
            report[port] = "answered"
        except ConnectionRefusedError:
            report[port] = "refused"
        except socket.timeout:
            report[port] = "taken"
print(json.dumps(report))
