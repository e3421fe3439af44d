"""Callbacks (eama.training.callbacks): the hooks a run calls, in order; metrics a hook adds are logged;
a requested stop leaves a resumable run."""
import pytest

from eama.storage.checkpoint import load_checkpoint
from eama.storage.metrics_log import read_metrics
from eama.training.callbacks import Callback, Callbacks
from eama.training.experiment import Experiment

SMALL = ["experiment=smoke", "arch=mlp", "teams.ants.mlp.hidden=[16]", "teams.bugs.mlp.hidden=[16]"]


class Recorder(Callback):
    def __init__(self):
        self.calls = []

    def on_setup(self, exp):
        self.calls.append(("setup", exp.counters["epoch"]))

    def on_phase_start(self, exp, phase):
        self.calls.append(("phase_start", phase["name"]))

    def on_batch_collected(self, exp, data, metrics):
        assert "train/ants/kl" not in metrics  # before the update
        self.calls.append(("collected", exp.counters["epoch"] + 1))
        metrics["custom/live_ants"] = float(data["ants", "info", "alive"].float().sum())

    def on_batch_end(self, exp, data, metrics):
        assert "train/ants/kl" in metrics and "time/collect_s" in metrics  # after the update
        self.calls.append(("batch_end", exp.counters["epoch"]))

    def on_evaluation_end(self, exp, phase, metrics):
        self.calls.append(("evaluation", phase["name"], metrics["eval/episodes"]))

    def on_phase_end(self, exp, record):
        self.calls.append(("phase_end", record["name"], "eval" in record))

    def on_run_end(self, exp, summary):
        self.calls.append(("run_end", (exp.run_dir / "summary.json").exists()))

    def on_close(self, exp):
        self.calls.append(("close",))


def test_hooks_in_order_and_added_metrics_logged(tmp_path):
    rec = Recorder()
    exp = Experiment.from_overrides([*SMALL, f"run_dir={tmp_path / 'r'}"], callbacks=[rec])
    exp.run()
    # smoke: 2 epochs, one per curriculum phase, 2 evaluation episodes at each phase end
    assert rec.calls == [("setup", 0),
                         ("phase_start", "stage1"), ("collected", 1), ("batch_end", 1), ("evaluation", "stage1", 2),
                         ("phase_end", "stage1", True),
                         ("phase_start", "stage2"), ("collected", 2), ("batch_end", 2), ("evaluation", "stage2", 2),
                         ("phase_end", "stage2", True),
                         ("close",), ("run_end", True)]
    live = read_metrics(tmp_path / "r")["custom/live_ants"]
    assert [e for e, _ in live] == [1, 2]
    # 4 envs x 8 steps x 2 ants: at most 64 live ant-steps, and some ants are alive at the start
    assert all(0 < v <= 64 for _, v in live)


class StopAfter(Callback):
    def __init__(self, epoch):
        self.epoch = epoch

    def on_batch_end(self, exp, data, metrics):
        if exp.counters["epoch"] == self.epoch:
            exp.request_stop(f"stop at {self.epoch}")


def test_requested_stop_is_resumable(tmp_path):
    run = tmp_path / "r"
    out = Experiment.from_overrides([*SMALL, "train.epochs=4", f"run_dir={run}"], callbacks=[StopAfter(1)]).run()
    assert out["stopped"] == "stop at 1" and not (run / "summary.json").exists()
    assert load_checkpoint(run / "checkpoints" / "last.pt")["counters"]["epoch"] == 1
    summary = Experiment.from_overrides([f"resume={run}"]).run()
    assert summary["counters"]["epoch"] == 4 and [p["name"] for p in summary["phases"]] == ["stage1", "stage2"]
    epochs = sorted({e for e, _ in read_metrics(run)["collection/ants/reward"]})
    assert epochs == [1, 2, 3, 4]  # every epoch logged once across the stop


def test_a_callback_must_be_a_callback():
    with pytest.raises(TypeError, match="not an eama.training.callbacks.Callback"):
        Callbacks([object()])


def test_print_metrics_lines_are_strict_json(capsys):
    """A rate over no finished episode is NaN in the metrics; the console line says null (strict JSON)."""
    import json
    from types import SimpleNamespace

    from eama.training.callbacks import PrintMetrics

    exp = SimpleNamespace(counters={"epoch": 4})
    PrintMetrics(2).on_batch_end(exp, None, {"a": 0.123456, "rate": float("nan"), "n": 3, "note": "x"})
    PrintMetrics(3).on_batch_end(exp, None, {"a": 1.0})  # epoch 4 is not a multiple of 3: nothing
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1
    row = json.loads(lines[0], parse_constant=lambda c: pytest.fail(f"{c} in a console line"))
    assert row == {"epoch": 4, "a": 0.1235, "rate": None}
