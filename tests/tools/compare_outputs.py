#!/usr/bin/env python3
"""Compares the e2e suite's outputs of two checkouts, file by file.

Run the suite in each checkout with its folders kept, then compare:

    ARMARL_TEST_KEEP=/tmp/keep-before cargo test --release -p armarl-tests --test e2e
    ARMARL_TEST_KEEP=/tmp/keep-after  cargo test --release -p armarl-tests --test e2e
    python3 tests/tools/compare_outputs.py /tmp/keep-before /tmp/keep-after

Files of the wall clock or of the process (timing.csv, logs, run ids, pids, locks, each
role's counts under comm/) differ by nature and are skipped. A checkpoint is compared by
its tensors and its metadata as a map (its JSON header's key order follows a hash map's).
Prints every other file that differs or exists on one side only; exits 1 if one differs.
"""
import json
import os
import struct
import sys

SKIPPED = {"timing.csv", "run_id", "processes", ".lock", "events.log"}
SKIPPED_DIRS = {"logs", "comm"}


def safetensors(path):
    data = open(path, "rb").read()
    n = struct.unpack("<Q", data[:8])[0]
    return json.loads(data[8 : 8 + n]), data[8 + n :]


def files(root):
    out = set()
    for d, dirs, names in os.walk(root):
        dirs[:] = [x for x in dirs if x not in SKIPPED_DIRS]
        for name in names:
            if name not in SKIPPED and not name.endswith(".log"):
                out.add(os.path.relpath(os.path.join(d, name), root))
    return out


def main(before, after):
    a, b = files(before), files(after)
    same, differ = 0, []
    for rel in sorted(a & b):
        pa, pb = os.path.join(before, rel), os.path.join(after, rel)
        if rel.endswith(".safetensors"):
            equal = safetensors(pa) == safetensors(pb)
        else:
            equal = open(pa, "rb").read() == open(pb, "rb").read()
        if equal:
            same += 1
        else:
            differ.append(rel)
    for rel in differ:
        print(f"differs: {rel}")
    for rel in sorted(a - b):
        print(f"only in {before}: {rel}")
    for rel in sorted(b - a):
        print(f"only in {after}: {rel}")
    print(f"{same} files identical, {len(differ)} differ, {len(a - b)} + {len(b - a)} on one side only")
    return 1 if differ else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(f"usage: {sys.argv[0]} BEFORE_DIR AFTER_DIR")
    sys.exit(main(sys.argv[1], sys.argv[2]))
