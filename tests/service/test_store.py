"""Store, runner and settings in-process: ids never become paths, files appear only whole, restart
recovery, typed settings from file and environment."""
from __future__ import annotations

import pytest

from drawbar.consists.scenario import validate
from drawbar.service.runner import MARKER, STAGING_PREFIX, run_to_dir
from drawbar.service.settings import Settings, SettingsError, load_settings
from drawbar.service.store import FAILED, QUEUED, RESTART_REASON, RUNNING, NotFound, Store

from .conftest import TOKEN, impact_doc


@pytest.mark.parametrize("bad", ["../x", "..", "/etc/passwd", "0" * 31, "0" * 33, "A" * 32, "0" * 31 + "/",
                                 "0" * 32 + "\n", ""])
def test_ids_that_are_not_uuids_never_reach_the_file_system(tmp_path, bad):
    st = Store(tmp_path)
    with pytest.raises(NotFound):
        st.run_dir(bad)
    with pytest.raises(NotFound):
        st.get_run(bad)
    st.close()


def test_files_appear_only_when_whole(tmp_path):
    """While the run computes, the run folder does not exist yet: the files are written into a hidden
    staging folder beside it, swapped in whole at the end. Progress is reported after each 0.5 s of
    wall time and at the end of the simulation (before anything is published); the simulated time is
    doubled until a progress call came, instead of assuming how long a given run takes."""
    doc = impact_doc()
    doc["solver"]["max_step_s"] = 2e-4
    t_end = 3.0
    for attempt in range(8):
        out = tmp_path / f"run{attempt}"
        seen = []

        def progress(t, t_end):
            seen.append((out.exists(), sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(STAGING_PREFIX))))

        doc["run"]["t_end_s"] = t_end
        s = run_to_dir(validate(doc), "", out, progress, rrd=False)
        if seen:
            break
        t_end *= 2
    assert seen, f"no progress call even with t_end_s = {t_end}"
    assert all(not exists and len(staged) == 1 for exists, staged in seen), seen
    names = {p.name for p in out.iterdir()}
    assert {"summary.json", "run.mcap", MARKER} <= names
    assert not any(n.startswith(".") for n in names - {MARKER})
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(STAGING_PREFIX)]  # staging gone
    assert s["status"] == "complete"


def test_a_short_run_reports_its_end_once_at_least(tmp_path):
    """However short the run's wall time (the compiled loop may take all of it in one call), the
    progress callback hears the simulation's end, at ``t == t_end``."""
    calls = []
    doc = impact_doc()
    doc["run"]["t_end_s"] = 0.05
    run_to_dir(validate(doc), "", tmp_path / "run", lambda t, t_end: calls.append((t, t_end)), rrd=False)
    assert calls and calls[-1] == (pytest.approx(0.05, abs=1e-12), 0.05)


def test_failed_run_publishes_only_its_recording_marked_incomplete(tmp_path):
    """The progress callback raises at its first call (at the latest the end of the simulation, before
    the summary and reports are written)."""
    out = tmp_path / "run"

    def boom(t, t_end):
        raise RuntimeError("stop")

    doc = impact_doc()
    doc["run"]["t_end_s"] = 3.0
    doc["solver"]["max_step_s"] = 2e-4
    with pytest.raises(RuntimeError):
        run_to_dir(validate(doc), "", out, boom, rrd=False)
    # no results (summary, reports) and no staging left; the log is kept, closed and marked incomplete
    assert sorted(p.name for p in out.iterdir()) == sorted([MARKER, "run.mcap"])
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(STAGING_PREFIX)]
    from drawbar.logs.mcap_reader import read_run
    log = read_run(out / "run.mcap")
    assert log.status == "incomplete" and "RuntimeError" in log.reason


def test_recover_marks_running_failed_and_keeps_queued(tmp_path):
    st = Store(tmp_path)
    a = st.create_run("a", 1.0, "{}", "json")
    b = st.create_run("b", 1.0, "{}", "json")
    c = st.create_run("c", 1.0, "{}", "json")
    assert st.mark_running(a.id) and st.mark_running(c.id)
    st.finish(c.id, "complete")
    (st.run_dir(a.id) / f"{STAGING_PREFIX}x").mkdir()
    st.close()
    st = Store(tmp_path)
    failed, queued = st.recover()
    assert failed == [a.id] and queued == [b.id]
    ra = st.get_run(a.id)
    assert ra.status == FAILED and ra.error == RESTART_REASON and list(st.run_dir(a.id).iterdir()) == []
    assert st.get_run(b.id).status == QUEUED and st.get_run(c.id).status == "complete"
    assert not st.mark_running(c.id)  # only a queued run can start
    assert st.integrity_ok()
    assert st.recover() == ([], [b.id])  # idempotent
    assert st.count(RUNNING) == 0
    st.close()


def test_settings_file_env_overrides(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text(f'port = 9001\ntokens = ["{TOKEN}"]\nmax_vehicles = 50\n')
    s = load_settings(cfg, env={"DRAWBAR_MAX_VEHICLES": "60", "DRAWBAR_WORKERS": "3"}, port=None, host="0.0.0.0")
    assert (s.port, s.max_vehicles, s.workers, s.host, s.tokens) == (9001, 60, 3, "0.0.0.0", (TOKEN,))
    s.check_bind()  # beyond loopback with a token: allowed
    with pytest.raises(SettingsError, match="not a loopback address"):
        load_settings(env={}, host="0.0.0.0").check_bind()
    for host in ("127.0.0.1", "::1", "localhost", "127.8.0.1"):
        load_settings(env={}, host=host).check_bind()
    with pytest.raises(SettingsError, match="workers"):
        load_settings(env={"DRAWBAR_WORKERS": "many"})
    with pytest.raises(SettingsError, match="unknown|Extra"):
        load_settings(env={}, colour="red")
    assert Settings().host == "127.0.0.1"
