"""Ground truth over the zenoh link: loss and added latency on loopback.

A publisher process sends motion-capture ``geometry_msgs/PoseStamped`` samples at 1 kHz
(rmw_zenoh keys with the 33-byte attachment, ``CongestionControl.BLOCK``) through a
router-mode session (as an rmw_zenoh node publishes through ``rmw_zenohd``) to the zenoh
backend's own client session and receive path (``PoseStream``): publisher -> router ->
backend, two hops on loopback. Sequence numbers make every loss visible. The added latency of a sample is its
receive time minus its capture stamp (same host clock).

    python benchmarks/zenoh_link.py            # 60 s at 1 kHz (the issue's figure)
    python benchmarks/zenoh_link.py --seconds 5
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time

import numpy as np

PUBLISHER = r"""
import sys, time
import zenoh
from isoplan.backends import rosio
from isoplan.backends.zenoh.keys import Attacher, KeyScheme
from isoplan.backends.zenoh.link import LinkSettings, open_session
endpoint, rate, seconds = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
keys = KeyScheme("rmw_zenoh")
session = open_session(LinkSettings(connect=(endpoint,), mode="peer"))
pub = session.declare_publisher(keys.publish_key("vrpn_mocap/robot/pose", rosio.POSE_STAMPED),
                                congestion_control=zenoh.CongestionControl.BLOCK)
attacher = Attacher()
time.sleep(1.0)  # let the subscription propagate
n = int(rate * seconds)
t0 = time.perf_counter()
for i in range(n):
    target = t0 + i / rate
    while (now := time.perf_counter()) < target:
        if target - now > 0.0005:
            time.sleep(target - now - 0.0003)
    stamp = time.time_ns()
    raw = rosio.serialize(rosio.pose_stamped(stamp, 0.001 * i, 0.0, 0.0, "mocap"))
    pub.put(raw, attachment=attacher.next(stamp))
time.sleep(0.5)
session.close()
print(n)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    args = ap.parse_args()

    from isoplan.backends import rosio
    from isoplan.backends.zenoh.keys import KeyScheme
    from isoplan.backends.zenoh.link import LinkSettings, open_session
    from isoplan.backends.zenoh.streams import PoseStream

    # as the backend does in open(): build rosbags' typestore and decoder before the stream
    rosio.deserialize(
        rosio.serialize(rosio.pose_stamped(1, 0.0, 0.0, 0.0, "m")), rosio.POSE_STAMPED
    )
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    router = open_session(LinkSettings(connect=(), listen=(endpoint,), mode="router"))
    keys = KeyScheme("rmw_zenoh")
    topic = "vrpn_mocap/robot/pose"
    stream = PoseStream(
        topic, keys.subscribe_key(topic, rosio.POSE_STAMPED), rosio.POSE_STAMPED, True
    )
    client = open_session(LinkSettings(connect=(endpoint,), mode="client"))
    sub = client.declare_subscriber(stream.key, stream)
    proc = subprocess.run(
        [sys.executable, "-c", PUBLISHER, endpoint, str(args.rate), str(args.seconds)],
        capture_output=True,
        text=True,
        check=True,
    )
    sent = int(proc.stdout.strip().splitlines()[-1])
    time.sleep(0.2)
    sub.undeclare()
    client.close()
    router.close()
    stamps, rows = stream.since(0)
    latency_ms = (rows[:, 0] - stamps) / 1e6
    span = (stamps[-1] - stamps[0]) / 1e9 if stamps.size > 1 else 0.0
    print(f"ground truth at {args.rate:g} Hz for {args.seconds:g} s "
          "(rmw_zenoh keys, BLOCK, publisher -> router -> backend client)")  # fmt: skip
    print(f"sent {sent}, received {stamps.size}, lost (sequence gaps) {stream.lost}, "
          f"lost (count) {sent - stamps.size}, decode errors {int(stream.error is not None)}")  # fmt: skip
    print(f"achieved rate {(stamps.size - 1) / span:.1f} Hz" if span else "achieved rate n/a")
    print(
        "added latency (receive - capture stamp): "
        f"median {np.median(latency_ms):.3f} ms, p99 {np.percentile(latency_ms, 99):.3f} ms, "
        f"max {latency_ms.max():.3f} ms (target median < 1 ms)"
    )


if __name__ == "__main__":
    main()
