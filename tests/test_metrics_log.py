"""metrics.csv as a killed run leaves it: a torn last line (cut inside a field, or cut whole but
without its newline) is left out by the readers and dropped on resume, so a resumed run's rows
never glue onto it; a malformed row elsewhere is an error naming the file and line."""
import csv

import pytest

from eama.storage.metrics_log import HEADER, read_metrics, truncate_metrics
from eama.studies.progress import run_state

ROWS = [[1, 64, "stage1", "a", "1.5"], [1, 64, "stage1", "b", "0.25"], [2, 128, "stage1", "a", "2.5"],
        [2, 128, "stage1", "b", "0.123"]]


def _write(path, rows, tail=""):
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows([HEADER, *rows])
        f.write(tail)


@pytest.mark.parametrize("tail", ["3,192,stage1,a", "3,192,stage1,a,", "3,192,stage1,a,3.", "3,19"])
def test_a_torn_last_line_is_left_out(tmp_path, tail):
    _write(tmp_path / "metrics.csv", ROWS, tail)
    assert read_metrics(tmp_path) == {"a": [(1, 1.5), (2, 2.5)], "b": [(1, 0.25), (2, 0.123)]}
    state = run_state(tmp_path)
    assert (state["state"], state["epoch"]) == ("stopped", 0)  # no time/* rows: nothing timed yet


def test_a_whole_row_without_its_newline_is_torn(tmp_path):
    """The kill cut '0.123\\r\\n' to '0.12': the fields parse, the row is still torn."""
    p = tmp_path / "metrics.csv"
    _write(p, ROWS[:3], "2,128,stage1,b,0.12")
    assert read_metrics(tmp_path)["b"] == [(1, 0.25)]
    truncate_metrics(p, 2)
    with open(p, "a", newline="") as f:  # the resumed run logs epoch 2's b again, then epoch 3
        csv.writer(f).writerows([[2, 128, "stage1", "b", "0.123"], [3, 192, "stage1", "a", "3.5"]])
    assert read_metrics(tmp_path) == {"a": [(1, 1.5), (2, 2.5), (3, 3.5)], "b": [(1, 0.25), (2, 0.123)]}


def test_truncation_drops_rows_after_the_checkpoint_and_says_when_rows_are_missing(tmp_path, capsys):
    p = tmp_path / "metrics.csv"
    _write(p, ROWS)
    before = p.read_bytes()
    truncate_metrics(p, 2)
    assert p.read_bytes() == before and capsys.readouterr().err == ""  # nothing to drop: untouched
    truncate_metrics(p, 1)
    assert read_metrics(tmp_path) == {"a": [(1, 1.5)], "b": [(1, 0.25)]} and "dropped 2 rows" in capsys.readouterr().err
    truncate_metrics(p, 5)  # a checkpoint past the last row: the metrics of epochs 2-5 are gone, said so
    assert "epochs 2-5 have no metrics" in capsys.readouterr().err


def test_a_malformed_row_before_the_last_is_an_error_naming_it(tmp_path):
    _write(tmp_path / "metrics.csv", [ROWS[0], [1, 64, "stage1", "b"], ROWS[2]])
    with pytest.raises(ValueError, match=r"metrics.csv, line 3: '1,64,stage1,b' is not a row of epoch,frames"):
        read_metrics(tmp_path)
    # Resume drops nothing it cannot account for: the damaged file is named, and left as it is.
    before = (tmp_path / "metrics.csv").read_bytes()
    with pytest.raises(ValueError, match=r"metrics.csv, line 3: '1,64,stage1,b' is not a row of .*fix or delete that "
                                         r"line, then resume"):
        truncate_metrics(tmp_path / "metrics.csv", 1)
    assert (tmp_path / "metrics.csv").read_bytes() == before
    # status names it too, instead of counting the run as "0/N stopped".
    (tmp_path / "config.json").write_text('{"train": {"epochs": 120}}')
    state = run_state(tmp_path)
    assert state["state"] == "broken" and "metrics.csv, line 3: '1,64,stage1,b' is not a row" in state["problem"]
    (tmp_path / "config.json").write_text('{"train": ')
    state = run_state(tmp_path)
    assert state["state"] == "broken" and "config.json: not a readable config (JSONDecodeError" in state["problem"]
    (tmp_path / "metrics.csv").write_text("name,value\r\na,1\r\n")
    with pytest.raises(ValueError, match="not a metrics.csv"):
        read_metrics(tmp_path)


def test_status_shows_a_broken_run_and_says_why():
    from eama.studies.progress import format_status

    entries = [{"study": "arch", "scenario": "3a2b", "folder": "f", "pool": "pool", "seeds": [0, 1],
                "rows": [{"label": "MAT", "matchup": "m", "runs": {0: {"state": "broken", "problem": "why"},
                                                                    1: {"state": "finished"}}}]}]
    text = format_status(entries)
    assert "BROKEN (below)" in text and "done" in text
    assert "finished 1, broken 1" in text and text.splitlines()[-1] == "  broken: pool/m-s0: why"


def test_the_compact_format_reads_as_the_csv(tmp_path):
    import gzip

    from eama.storage.metrics_log import COMPACT, metric_phases, metrics_path, write_compact

    raw = tmp_path / "raw"
    raw.mkdir()
    _write(raw / "metrics.csv", ROWS + [[3, 192, "stage2", "a", "3.5"]])
    out = tmp_path / "export"
    out.mkdir()
    assert write_compact(raw / "metrics.csv", out / COMPACT)  # wide: one row per epoch, one column per metric
    # by hand: b was not logged in epoch 3, an empty cell; every value's text as it was logged
    assert gzip.decompress((out / COMPACT).read_bytes()).decode() == (
        "epoch,frames,phase,a,b\n1,64,stage1,1.5,0.25\n2,128,stage1,2.5,0.123\n3,192,stage2,3.5,\n")
    assert metrics_path(out) == out / COMPACT and metrics_path(raw) == raw / "metrics.csv"
    assert read_metrics(out) == read_metrics(raw) and read_metrics(out, "stage2") == {"a": [(3, 3.5)]}
    assert metric_phases(out) == ["stage1", "stage2"]
    first = (out / COMPACT).read_bytes()
    write_compact(raw / "metrics.csv", out / COMPACT)
    assert (out / COMPACT).read_bytes() == first  # no timestamp: the same run exports to the same bytes


def test_a_metrics_file_that_wide_would_not_read_back_alike_stays_long(tmp_path):
    import gzip

    from eama.storage.metrics_log import COMPACT, write_compact

    raw, out = tmp_path / "raw", tmp_path / "export"
    raw.mkdir()
    out.mkdir()
    twice = ROWS + [[2, 128, "stage1", "a", "2.75"]]  # a logged twice in epoch 2: one wide cell cannot hold both
    _write(raw / "metrics.csv", twice)
    assert not write_compact(raw / "metrics.csv", out / COMPACT)
    assert gzip.decompress((out / COMPACT).read_bytes()) == (raw / "metrics.csv").read_bytes()
    assert read_metrics(out) == read_metrics(raw) and read_metrics(out)["a"] == [(1, 1.5), (2, 2.5), (2, 2.75)]


@pytest.mark.parametrize("wide", [True, False])
def test_a_resume_turns_a_compact_file_back_into_the_csv_it_appends_to(tmp_path, wide):
    """A run exported in flight holds metrics.csv.gz; before its resume truncates and appends, restore_long
    writes the long rows back, each value's text as logged (the line written by hand), and removes the .gz."""
    from eama.storage.metrics_log import COMPACT, restore_long, write_compact

    rows = ROWS + ([] if wide else [[2, 128, "stage1", "a", "2.75"]])  # twice in one epoch: stored long
    raw, run = tmp_path / "raw", tmp_path / "run"
    raw.mkdir()
    run.mkdir()
    _write(raw / "metrics.csv", rows)
    assert write_compact(raw / "metrics.csv", run / COMPACT) is wide
    assert restore_long(run) and not (run / COMPACT).exists()
    assert read_metrics(run) == read_metrics(raw)
    with open(run / "metrics.csv", newline="") as f:
        back = list(csv.reader(f))
    assert back[0] == HEADER and back[2] == ["1", "64", "stage1", "b", "0.25"]
    assert not restore_long(run)  # metrics.csv there: nothing to do, nothing overwritten
    truncate_metrics(run / "metrics.csv", 1)  # what the resume does next
    assert read_metrics(run) == {"a": [(1, 1.5)], "b": [(1, 0.25)]}


def test_a_torn_last_line_is_left_out_of_the_compact_file(tmp_path):
    """An export of a run in flight may catch its last line half written: the compact file leaves it out, as
    the readers and the resume do (written in, it would be a damaged row, or a wrong value, in the export)."""
    from eama.storage.metrics_log import COMPACT, restore_long, write_compact

    raw, out = tmp_path / "raw", tmp_path / "out"
    raw.mkdir()
    out.mkdir()
    _write(raw / "metrics.csv", ROWS, tail="3,192,stage1,a,3.")  # five fields, cut inside the value
    assert write_compact(raw / "metrics.csv", out / COMPACT)
    assert read_metrics(out) == read_metrics(raw) == {"a": [(1, 1.5), (2, 2.5)], "b": [(1, 0.25), (2, 0.123)]}
    assert restore_long(out) and read_metrics(out)["a"] == [(1, 1.5), (2, 2.5)]


def test_a_run_folder_with_both_metrics_files_resumes_only_when_they_agree(tmp_path):
    """A restore cut short leaves both files alike: the .gz goes. An export copied over an older folder of the run
    leaves two that differ: an error naming both and how far each reaches, and neither is touched."""
    from eama.storage.metrics_log import COMPACT, restore_long, write_compact

    run = tmp_path / "run"
    run.mkdir()
    _write(run / "metrics.csv", ROWS)
    write_compact(run / "metrics.csv", run / COMPACT)
    assert not restore_long(run) and not (run / COMPACT).exists() and read_metrics(run)["a"] == [(1, 1.5), (2, 2.5)]
    write_compact(run / "metrics.csv", run / COMPACT)  # the export, to epoch 2 ...
    _write(run / "metrics.csv", ROWS[:2])  # ... over an older metrics.csv, to epoch 1
    before = (run / "metrics.csv").read_bytes(), (run / COMPACT).read_bytes()
    with pytest.raises(ValueError, match=r"holds both metrics.csv \(to epoch 1\) and metrics.csv.gz \(to epoch 2\) "
                                         r"with other rows: keep the one this run resumes from"):
        restore_long(run)
    assert ((run / "metrics.csv").read_bytes(), (run / COMPACT).read_bytes()) == before


def test_a_damaged_row_of_a_compact_file_is_named_by_its_own_line(tmp_path):
    """In the wide metrics.csv.gz one line holds every metric of an epoch: the error names that line of
    the file (line 3 here, counted by hand), not the position among the long rows it expands to."""
    import gzip

    from eama.storage.metrics_log import COMPACT

    text = "epoch,frames,phase,a,b\n1,64,stage1,1.5,0.25\n2,128,stage1,2.5\n3,192,stage2,3.5,1\n"
    (tmp_path / COMPACT).write_bytes(gzip.compress(text.encode()))
    with pytest.raises(ValueError, match=r"metrics.csv.gz, line 3: '2,128,stage1,2.5' is not a row of"):
        read_metrics(tmp_path)


def test_a_run_just_started_has_a_metrics_csv_with_no_rows_not_a_broken_one(tmp_path):
    """The header is on disk as soon as the log opens (before the first epoch is logged), so status and
    the readers see an empty log, not a broken file."""
    from eama.schema.config import Config
    from eama.storage.metrics_log import MetricsLog

    cfg = Config()
    cfg.logger.wandb = False
    log = MetricsLog(tmp_path, cfg, {"epoch": 0, "frames": 0})
    log.open()
    try:
        assert (tmp_path / "metrics.csv").read_text().splitlines() == [",".join(HEADER)]
        assert read_metrics(tmp_path) == {}
        assert run_state(tmp_path)["state"] not in ("broken", "finished")
    finally:
        log.close()
