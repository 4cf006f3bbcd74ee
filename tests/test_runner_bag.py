"""The run bag: ROS 2 messages in MCAP beside the store, with trial markers (architecture.md)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
from fakes import fake_record, make_schedule
from isoplan.runner.bag import RunBag, segment_path, segments
from isoplan.runner.outcomes import Outcome, TrialResult
from isoplan.runner.progress import make_progress
from isoplan.runner.store import now
from isoplan.spec.trial import OccupancyGrid


def _read(path: Path) -> list[tuple[str, int, object]]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        return [(c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]


def _result(trial, outcome=Outcome.COMPLETED) -> TrialResult:
    t0 = now()
    record = fake_record(trial) if outcome is not Outcome.INFRASTRUCTURE_ERROR else None
    return TrialResult(trial, outcome, "", t0, now(), record)


def test_bag_holds_markers_poses_odometry_events_and_map(tmp_path: Path) -> None:
    store = tmp_path / "isoplan.db"
    trials = make_schedule(3)
    started = now()
    path = segment_path(store, "RUN")
    assert path == tmp_path / "isoplan-runs" / "RUN.mcap"
    bag = RunBag(path, started)
    results = [_result(trials[0]), _result(trials[1], Outcome.INFRASTRUCTURE_ERROR), _result(trials[2])]  # fmt: skip
    results[2].record.occupancy_map = OccupancyGrid(np.array([[0, 100, -1]], dtype=np.int8), 0.05, (0.0, 0.0, 0.0))  # fmt: skip
    for r in results:
        bag.write_trial(r)
    bag.close()
    assert bag.error is None
    msgs = _read(path)
    stamps = [t for _, t, _ in msgs]
    assert stamps == sorted(stamps)
    markers = [json.loads(m.data) for topic, _, m in msgs if topic == "/isoplan/trial"]
    assert [(m["event"], m["trial_id"], m["outcome"]) for m in markers] == [
        (e, r.trial.trial_id, r.outcome.value) for r in results for e in ("start", "end")
    ]
    assert set(markers[0]) == {"event", "trial_id", "clause", "configuration_key", "repetition", "outcome"}  # fmt: skip
    poses = [m for topic, _, m in msgs if topic == "/isoplan/ground_truth"]
    assert len(poses) == 2 * len(results[0].record.ground_truth)
    assert poses[0].header.frame_id == "facility"
    assert abs(poses[-1].pose.position.x - results[2].record.ground_truth[-1, 1]) < 1e-12
    assert sum(topic == "/isoplan/odom" for topic, _, _ in msgs) == len(poses)
    (grid,) = [m for topic, _, m in msgs if topic == "/isoplan/map"]
    assert (grid.info.width, grid.info.height) == (3, 1) and list(grid.data) == [0, 100, -1]
    events = [json.loads(m.data) for topic, _, m in msgs if topic == "/isoplan/events"]
    assert events[0]["kind"] == "goal_reached"
    # a resumed run appends a new segment and never rewrites the first
    assert segment_path(store, "RUN") == tmp_path / "isoplan-runs" / "RUN.1.mcap"
    second = RunBag(segment_path(store, "RUN"), started)
    second.write_trial(_result(trials[0]))
    second.close()
    assert segments(store, "RUN") == [path, tmp_path / "isoplan-runs" / "RUN.1.mcap"]
    assert _read(segments(store, "RUN")[1])[0][1] > stamps[-1]


def test_an_unwritable_bag_only_warns(tmp_path: Path) -> None:
    (tmp_path / "isoplan-runs").write_text("a file where the directory should be")
    bag = RunBag(segment_path(tmp_path / "isoplan.db", "RUN"), now())
    bag.write_trial(_result(make_schedule(1)[0]))
    bag.close()
    assert bag.error and "not written" in bag.error


def test_progress_plain_and_live(tmp_path: Path) -> None:
    trials = make_schedule(2)
    for live in (False, True):
        out = io.StringIO()
        progress = make_progress(out, live=live)
        progress.start(3, {"completed": 1, "pending": 2})
        for t, o in zip(trials, (Outcome.COMPLETED, Outcome.FAILED_BY_ROBOT), strict=True):
            progress.trial_started(t)
            r = _result(t, o)
            r.reason = "localisation lost" if o is Outcome.FAILED_BY_ROBOT else ""
            progress.trial_finished(r)
        progress.stop()
        text = out.getvalue()
        assert "localisation lost" in text
        assert progress.done == 3 and progress.counts["completed"] == 2
        if not live:
            assert "resuming: 1 of 3" in text and "[3/3]" in text


def test_a_cut_bag_is_readable_up_to_its_last_flushed_trial(tmp_path: Path) -> None:
    from isoplan.runner.bag import last_stamp_ns

    path = segment_path(tmp_path / "isoplan.db", "RUN")
    bag = RunBag(path, now())
    for t in make_schedule(10):
        bag.write_trial(_result(t))
    data = path.read_bytes()  # never closed: the process "died" here
    path.write_bytes(data[: len(data) * 2 // 3])
    end = last_stamp_ns(path)
    assert end is not None and end > bag.run_start_ns
    nxt = RunBag(segment_path(tmp_path / "isoplan.db", "RUN"), now())
    assert nxt.path.name == "RUN.1.mcap" and nxt.run_start_ns + nxt._next_offset_ns > end


def test_vectorised_cdr_matches_rosbags_byte_for_byte() -> None:
    from isoplan.backends import rosio
    from isoplan.backends.rosio import odometry_cdr, pose_stamped_cdr

    rows = np.array([[0.0, 1.25, -2.5, 37.0], [1.5, -0.1, 0.2, -179.0]])
    stamps = np.array([1_797_000_000_123_456_789, 5], dtype=np.int64)
    fast = pose_stamped_cdr(stamps, rows)
    odo = odometry_cdr(stamps, rows)
    for i, (s, r) in enumerate(zip(stamps.tolist(), rows, strict=True)):
        assert fast[i] == rosio.serialize(rosio.pose_stamped(s, r[1], r[2], r[3], "facility"))
        assert odo[i] == rosio.serialize(rosio.odometry(s, r[1], r[2], r[3]))


def test_resume_backfills_stored_trials_missing_from_the_bag(tmp_path: Path) -> None:
    from isoplan.runner.bag import scan_segment

    store = tmp_path / "isoplan.db"
    trials = make_schedule(8)
    first = RunBag(segment_path(store, "RUN"), now())
    for t in trials[:5]:
        first.write_trial(_result(t))
    first.close()
    second = RunBag(segment_path(store, "RUN"), now())
    assert second.in_earlier_segments == {t.trial_id for t in trials[:5]}
    assert second.backfill(_result(t) for t in trials) == 3
    second.close()
    assert scan_segment(second.path)[1] == {t.trial_id for t in trials[5:]}
