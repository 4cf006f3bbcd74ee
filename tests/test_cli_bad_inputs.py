"""Bad inputs across commands: a one-line error, exit 2, nothing written (found on review)."""

from __future__ import annotations

from pathlib import Path

import pytest
from isoplan.runner.cli import main

ROOT = Path(__file__).resolve().parents[1]
POSE = str(ROOT / "plans" / "pose.yaml")
GARBAGE = b"\x1f\x8b\x08\x00garbage\xff\xfe"


def run_cli(capsys, *args: str) -> tuple[int, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, err


def test_unwritable_output_files(tmp_path: Path, capsys) -> None:
    for args in (["schema", "-o", "/proc/no/schema.json"], ["compile", POSE, "-o", "/proc/no/t.txt"]):  # fmt: skip
        code, err = run_cli(capsys, *args)
        assert code == 2 and "cannot write /proc/no/" in err


def test_compile_table_goes_to_the_output_file(tmp_path: Path, capsys) -> None:
    out = tmp_path / "schedule.txt"
    code, _ = run_cli(capsys, "compile", POSE, "-o", str(out))
    assert code == 0 and "total" in out.read_text() and "pose" in out.read_text()


@pytest.mark.parametrize(
    "name, args, message",
    [
        ("none", [], "the replay backend needs a log"),
        ("missing", ["--log", "nope.mcap"], "log nope.mcap does not exist"),
    ],
)
def test_replay_without_a_usable_log_records_no_run(tmp_path: Path, capsys, name, args, message) -> None:  # fmt: skip
    store = tmp_path / "s.db"
    code, err = run_cli(capsys, "run", POSE, "--backend", "replay", "--store", str(store), *args)
    assert code == 2 and message in err and not store.exists()


@pytest.mark.parametrize(
    "suffix, message",
    [(".csv", "not a CSV text file"), (".yaml", "not a replay manifest (a YAML text file)")],
)
def test_binary_garbage_logs(tmp_path: Path, capsys, suffix: str, message: str) -> None:
    log = tmp_path / f"g{suffix}"
    log.write_bytes(GARBAGE)
    code, err = run_cli(capsys, "run", POSE, "--backend", "replay", "--log", str(log), "--store", str(tmp_path / "s.db"))  # fmt: skip
    assert code == 2 and message in err


def test_binary_garbage_lab_profile(tmp_path: Path) -> None:
    from isoplan.spec.errors import PlanError
    from isoplan.spec.lab_profile import load_lab_profile

    profile = tmp_path / "lab.yaml"
    profile.write_bytes(GARBAGE)
    with pytest.raises(PlanError, match="lab profile is not a YAML text file"):
        load_lab_profile(str(profile))


@pytest.mark.parametrize(
    "args, message",
    [
        (["--jobs", "100000"], "use at most --jobs"),
        (["--deadline-grace", "nan"], "--deadline-grace must be a finite number"),
    ],
)
def test_run_options_out_of_range(tmp_path: Path, capsys, args: list[str], message: str) -> None:
    store = tmp_path / "s.db"
    code, err = run_cli(capsys, "run", POSE, "--store", str(store), *args)
    assert code == 2 and message in err and not store.exists()


@pytest.mark.parametrize(
    "threshold, message",
    [
        ("nosuch=2mm", "unknown result name 'nosuch'"),
        ("A_p=-2mm", "cannot be negative"),
        ("A_pp=2mm", "did you mean 'A_p'?"),
    ],
)
def test_diff_thresholds_are_checked_before_anything_is_read(capsys, threshold, message) -> None:
    code, err = run_cli(capsys, "diff", "a.json", "b.json", "--threshold", threshold)
    assert code == 2 and message in err
