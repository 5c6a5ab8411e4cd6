"""The SQLite store: round trips, durability across a killed process, interrupted-run recovery."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from gateway.storage import Store
from gateway.storage.store import StorageError


def test_run_lifecycle_round_trip(tmp_path) -> None:
    with Store(tmp_path / "cell.sqlite3") as store:
        run_id = store.start_run("inspection", {"plan": 1}, plan="test-part")
        T = np.eye(4)
        store.record_point(run_id, "pad", 0, tip_tracker=[1.0, 2.0, 3.0], tmac_tracker=T,
                           robot_tcp=[1, 2, 3, 4, 5, 6], tracker_status=2, touched=True, raw_frame=bytes(88))
        store.record_feature(run_id, "pad", "plane", {"normal": np.array([0.0, 0.0, 1.0])})
        store.record_result(run_id, "bore", "diameter", actual=59.65, nominal=60.0, lower_tol=-0.5, upper_tol=0.5,
                            passed=True)
        store.finish_run(run_id, "passed", {"passed": True})
        run = store.run(run_id)
        assert (run.status, run.plan, run.summary) == ("passed", "test-part", {"passed": True})
        (point,) = store.points(run_id)
        assert point["tip_tracker"] == [1.0, 2.0, 3.0] and point["tmac_tracker"] == T.tolist()
        assert point["raw_frame"] == "00" * 88 and point["touched"] is True
        (result,) = store.results(run_id)
        assert result["deviation"] == pytest.approx(-0.35) and result["passed"] is True
        assert store.features(run_id)[0]["result"]["normal"] == [0.0, 0.0, 1.0]
        export = store.export_run(run_id)
        assert set(export) == {"run", "points", "features", "results", "events"}


def test_calibrations_are_versioned(tmp_path) -> None:
    with Store(tmp_path / "cell.sqlite3") as store:
        assert store.calibration() is None
        v1 = store.save_calibration({"T_tracker_robot": np.eye(4)}, {"rms": 0.1})
        T = np.eye(4)
        T[0, 3] = 5.0
        v2 = store.save_calibration({"T_tracker_robot": T}, {"rms": 0.05})
        assert v2 == v1 + 1
        assert store.calibration()["version"] == v2
        assert store.calibration()["transforms"]["T_tracker_robot"][0, 3] == 5.0
        assert store.calibration(v1)["quality"] == {"rms": 0.1}


def test_bad_records_are_refused_without_losing_data(tmp_path) -> None:
    with Store(tmp_path / "cell.sqlite3") as store:
        run_id = store.start_run("inspection")
        store.record_point(run_id, "pad", 0, tip_tracker=[0, 0, 0])
        with pytest.raises(StorageError):
            store.record_point(run_id, "pad", 0, tip_tracker=[9, 9, 9])  # same point twice
        with pytest.raises(StorageError):
            store.record_point(run_id + 100, "pad", 0)  # no such run
        with pytest.raises(StorageError):
            store.finish_run(run_id, "great")
        with pytest.raises(StorageError, match="no run"):
            store.run(run_id + 100)
        assert store.points(run_id)[0]["tip_tracker"] == [0, 0, 0]


def test_killed_writer_keeps_every_committed_point_and_run_is_marked_aborted(tmp_path) -> None:
    db = tmp_path / "cell.sqlite3"
    writer = textwrap.dedent(f"""
        import sys, time
        from gateway.storage import Store
        store = Store({str(db)!r})
        run_id = store.start_run("inspection", plan="test-part")
        for i in range(25):
            store.record_point(run_id, "pad", i, tip_tracker=[i, 0.0, 0.0])
            print(i, flush=True)
        time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", writer], stdout=subprocess.PIPE, text=True)
    acknowledged = []
    for line in proc.stdout:  # every printed index was acknowledged after its commit
        acknowledged.append(int(line))
        if len(acknowledged) == 25:
            break
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with Store(db) as store:
        assert store.recover_interrupted() == [1]
        run = store.run(1)
        assert run.status == "aborted" and "25 points kept" in run.reason
        assert [p["tip_tracker"][0] for p in store.points(1)] == acknowledged
        assert store.events(1)[0]["kind"] == "abort"
        assert store.recover_interrupted() == []
