"""``isoplan segments``: the trials found in a recording, shown and written as a manifest.

The recording follows the schedule of a real plan (plans/full.yaml reduced to clause 5,
4 trials P0 -> (5, 0)), with the operator nudging the robot about 1 cm at P0 between
trials (ISO 18646-2 5.4 a) and 1 mm motion-capture noise.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import recordings as rc
from fakes import small_plan
from isoplan.backends.base import BackendOptions
from isoplan.backends.replay import ReplayBackend
from isoplan.runner.cli import main
from isoplan.spec.compiler import compile_plan
from isoplan.spec.plan import load_plan

ARRIVALS = [(5.02, 0.01), (4.97, -0.02), (5.01, 0.03), (4.99, 0.0), (5.0, 0.01)]
T0 = 1_733_050_000.0


def _recording(path: Path, n: int, nudge: float = 0.012) -> Path:
    legs: list[tuple[tuple[float, float], float]] = [((0.0, 0.0), 0.0)]
    for a in ARRIVALS[:n]:
        legs += [(a, 3.0), ((0.0, 0.0), 2.0), ((nudge, 0.0), 1.5), ((0.0, 0.0), 2.5)]
    truth = rc.drive(legs, 0.5)
    rng = np.random.default_rng(7)
    xy = truth.xy + rng.normal(0.0, 0.001, truth.xy.shape)
    half = np.radians(truth.theta) / 2
    zeros = np.zeros(truth.t.size)
    rows = np.column_stack([truth.t + T0, xy, zeros, zeros, zeros, np.sin(half), np.cos(half)])
    np.savetxt(path, rows, fmt="%.9f", header="timestamp tx ty tz qx qy qz qw")
    return path


@pytest.fixture
def plan(tmp_path: Path) -> Path:
    return small_plan(tmp_path, trials=2)  # 2 loads x 2 = 4 trials, P0 (0, 0) -> (5, 0)


def test_segments_prints_the_split_and_writes_an_editable_manifest(tmp_path: Path, plan: Path, capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    trials = sorted(compile_plan(load_plan(plan)).trials, key=lambda t: t.order)
    log = _recording(tmp_path / "session.txt", 4)
    manifest = tmp_path / "out" / "manifest.yaml"
    manifest.parent.mkdir()
    assert main(["segments", str(log), "--plan", str(plan), "--out", str(manifest)]) == 0
    out = capsys.readouterr().out
    assert "4 of 4 scheduled trials found" in out
    lines = [line for line in out.splitlines() if line.strip()[:2] in {"1.", "2.", "3.", "4."}]
    assert [line.split()[1] for line in lines] == [t.trial_id for t in trials]
    for line, a in zip(lines, ARRIVALS, strict=False):
        rest = re.search(r"to rest at \((-?[\d.]+), (-?[\d.]+), (-?[\d.]+)\)", line)
        assert rest is not None, line
        assert [float(rest[1]), float(rest[2])] == pytest.approx(a, abs=5e-3)  # 1 mm noise
    text = manifest.read_text()
    assert "file: '../session.txt'" in text and text.count("- {trial:") == 4
    auto = ReplayBackend(BackendOptions(plan=None, settings={"log": str(log), "schedule": trials}))
    auto.open()
    edited = ReplayBackend(BackendOptions(plan=None, settings={"log": str(manifest), "schedule": trials}))  # fmt: skip
    edited.open()
    for t, a in zip(trials, ARRIVALS, strict=False):
        x, y = auto.execute(t, deadline=10.0), edited.execute(t, deadline=10.0)
        assert x.attained[0] == pytest.approx(y.attained[0], abs=1e-6)
        assert x.attained[0, :2] == pytest.approx(a, abs=2e-3)
        assert x.attained[0, 2] == pytest.approx(math.degrees(math.atan2(a[1], a[0])), abs=0.1)


def test_segments_shows_both_sides_when_the_schedule_disagrees(tmp_path: Path, plan: Path, capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    log = _recording(tmp_path / "session.txt", 5)  # one more trial than scheduled
    manifest = tmp_path / "manifest.yaml"
    assert main(["segments", str(log), "--plan", str(plan), "--out", str(manifest)]) == 1
    captured = capsys.readouterr()
    assert "4 of 4 scheduled trials found" in captured.out
    assert "the recording and the schedule disagree" in captured.err
    assert "departs from P0 (0, 0) again at" in captured.err and "scheduled: " in captured.err
    assert "isoplan segments LOG --plan PLAN --out manifest.yaml" in captured.err
    assert manifest.read_text().count("- {trial:") == 4
    short = _recording(tmp_path / "short.txt", 3)
    assert main(["segments", str(short), "--plan", str(plan)]) == 1
    err = capsys.readouterr().err
    assert "3 segments found for 4 scheduled trials" in err and "no departure from its P0" in err


def _cut_mcap(tum: Path, path: Path) -> Path:
    """The TUM recording as a PoseStamped MCAP (small zstd chunks) whose writer was killed
    after its last chunk: no summary, no footer."""
    import struct

    from isoplan.backends import rosio
    from isoplan.backends.logs.tum import read_tum
    from mcap.writer import CompressionType, Writer

    track = read_tum(tum)
    cdr = rosio.pose_stamped_records(track.t_ns, np.column_stack([np.zeros(len(track)), track.poses]), "mocap")  # fmt: skip
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, chunk_size=64 * 1024)
        w.start(profile="ros2", library="test")
        msgdef = rosio.typestore().generate_msgdef(rosio.POSE_STAMPED, ros_version=2)[0]
        sid = w.register_schema(name=rosio.POSE_STAMPED, encoding="ros2msg", data=msgdef.encode())
        ch = w.register_channel(
            topic="/isoplan/ground_truth", message_encoding="cdr", schema_id=sid
        )
        for t_ns, raw in zip(track.t_ns.tolist(), cdr, strict=True):
            w.add_message(ch, log_time=t_ns, data=raw.tobytes(), publish_time=t_ns)
        w.finish()
    data = path.read_bytes()
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)
    path.write_bytes(data[:summary_start])
    return path


def test_segments_of_a_recovered_bag_say_so_once(tmp_path: Path, plan: Path, capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    from isoplan.backends.logs.mcap_recover import scan

    cut = _cut_mcap(_recording(tmp_path / "session.txt", 4), tmp_path / "cut.mcap")
    recovered = scan(cut)
    assert recovered.truncated and recovered.chunks > 1
    assert main(["segments", str(cut), "--plan", str(plan)]) == 0
    captured = capsys.readouterr()
    assert "4 of 4 scheduled trials found" in captured.out
    line = f"warning: {cut}: MCAP cut short (no footer: the file ends after its last complete record); recovered {recovered.messages} messages from {recovered.chunks} complete chunks"  # fmt: skip
    assert captured.err.count(line) == 1 and captured.err.count("warning:") == 1, captured.err
    assert "cut short" not in captured.out  # said once, on stderr


def test_segments_bad_inputs_are_clear(tmp_path: Path, plan: Path, capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    assert main(["segments", str(tmp_path / "nope.txt"), "--plan", str(plan)]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2 3\n")
    assert main(["segments", str(bad), "--plan", str(plan)]) == 2
    assert "8 columns" in capsys.readouterr().err


def test_run_and_report_show_where_the_poses_came_from(tmp_path: Path, plan: Path, capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    log = _recording(tmp_path / "session.txt", 4)
    store = str(tmp_path / "isoplan.db")
    assert main(["run", str(plan), "--backend", "replay", "--log", str(log), "--store", store, "--yes"]) == 0  # fmt: skip
    assert main(["report", "last", "--store", store, "--out", str(tmp_path / "report")]) == 0
    capsys.readouterr()
    html = (tmp_path / "report" / "report.html").read_text(encoding="utf-8")
    assert html.count("data covers 100.0 % of the ") == 4  # the noisy path is longer than 5 m
    import json

    doc = json.loads((tmp_path / "report" / "report.json").read_text(encoding="utf-8"))
    rows = [t for c in doc["clauses"] for t in c["trials"]]
    assert len(rows) == 4 and all(r["data"].startswith("poses ") for r in rows)
