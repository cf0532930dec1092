"""A client of `iiwa-mj serve`: 50 goals on a 2 cm circle, one every 0.1 s, and the state lines read back."""

import json
import math
import subprocess
import sys
import threading
import time

server = subprocess.Popen(
    [sys.executable, "-m", "iiwa_mj.cli", "serve", "--json"],  # or: ["iiwa-mj", "serve", "--json"]
    stdin=subprocess.PIPE,
    stdout=subprocess.PIPE,
    text=True,
)
first = json.loads(server.stdout.readline())  # the first state line: where the tip starts
x, y, z = first["tip"]
states = []
reader = threading.Thread(target=lambda: states.extend(json.loads(line) for line in server.stdout))
reader.start()
start = time.monotonic()
for i in range(1, 51):
    angle = 2 * math.pi * i / 50  # a circle in the plane x = const, starting at the tip
    goal = [x, y - 0.02 + 0.02 * math.cos(angle), z + 0.02 * math.sin(angle)]
    server.stdin.write(json.dumps({"goal": goal}) + "\n")
    server.stdin.flush()
    time.sleep(max(0.0, start + 0.1 * i - time.monotonic()))  # on an absolute schedule: no drift
server.stdin.close()  # EOF: the server applies what it has, writes its last state line and ends (exit 0)
reader.join()
print(f"exit {server.wait()}; {len(states)} state lines; last: {json.dumps(states[-1])}")
print(f"worst error {1e3 * max(s['error_m'] for s in states):.3f} mm; {states[-1]['deadline_misses']} deadline misses")
