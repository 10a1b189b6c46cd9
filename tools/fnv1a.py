#!/usr/bin/env python3
"""64-bit FNV-1a, the hash behind the server's policy versions (`policy::content_hash`) and
the pinned frame hash of tests/tests/suite/ws_protocol.rs. Python standard library only.

    python3 tools/fnv1a.py policies/agent0.onnx policies/ppo18.onnx

prints each file's hash as 16 hex digits, the version the server gives the policy.
"""
import sys


def fnv1a(data: bytes) -> int:
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


if __name__ == "__main__":
    for path in sys.argv[1:]:
        with open(path, "rb") as f:
            print("%016x  %s" % (fnv1a(f.read()), path))
