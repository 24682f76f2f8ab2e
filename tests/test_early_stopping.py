"""Early stopping of the heavier training target (``surrogate_full``): the pure rule (a history of
held-out hit rates -> stop or not, which epoch is best), and a training run on a toy dataset that
stops, keeps the best epoch's weights and resumes to the same bits."""

import json
import math

import pytest
import torch

from repro.base.errors import ReproError
from repro.learned.data import build_dataset
from repro.learned.model import TiramisuConfig
from repro.interfaces.cli import main
from repro.learned.train import MONITOR, Stopping, early_stop, train

TINY = TiramisuConfig(down_blocks=(1,) * 6, up_blocks=(1,) * 6, bottleneck_layers=1, growth_rate=4,
                      out_chans_first_conv=8)
NAN = math.nan


@pytest.mark.parametrize("scores, patience, expected", [
    ([0.1], 1, Stopping(False, 0, 0)),
    ([0.1, 0.2, 0.3], 1, Stopping(False, 2, 0)),  # still improving
    ([0.1, 0.3, 0.2], 1, Stopping(True, 1, 1)),
    ([0.1, 0.3, 0.2], 2, Stopping(False, 1, 1)),
    ([0.1, 0.3, 0.3, 0.3], 2, Stopping(True, 1, 2)),  # a tie is no improvement: the earlier epoch stays best
    ([0.1, 0.3, 0.2, 0.31], 3, Stopping(False, 3, 0)),  # a later, strictly better epoch resets the count
    ([NAN, 0.2, NAN, NAN], 2, Stopping(True, 1, 2)),  # NaN (nothing scored) never improves
    ([NAN, NAN, NAN], 2, Stopping(True, 0, 2)),  # no rate at all: the first epoch is the best
    ([0.5, 0.4, 0.3, 0.2], 3, Stopping(True, 0, 3)),
])
def test_early_stop_rule(scores, patience, expected):
    assert early_stop(scores, patience) == expected
    assert early_stop(list(scores), patience) == early_stop(tuple(scores), patience)  # pure


def test_early_stop_refuses_what_it_cannot_judge():
    for bad in (0, -1, 1.5):
        with pytest.raises(ReproError, match="patience"):
            early_stop([0.1], bad)
    with pytest.raises(ReproError, match="at least one epoch"):
        early_stop([], 2)


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    root = tmp_path_factory.mktemp("es")
    build_dataset(root / "d0", name="d0", eps=0.0, n_maps=3, map_seed=5000, size=24, crop_px=48, val_fraction=0.34)
    return root / "d0"


def test_training_stops_keeps_the_best_epoch_and_resumes_to_the_same_bits(toy, tmp_path):
    kw = dict(config=TINY, lr=3e-3, seed=2, progress=False, log=str)
    a = train(toy, tmp_path / "a", epochs=6, patience=2, **kw)
    rec, hist = a["early_stopping"], a["history"]
    rates = [r[MONITOR] for r in hist]
    st = early_stop(rates, 2)
    assert rec["best_epoch"] == st.best + 1 and rec["epochs_run"] == len(hist) <= 6
    assert rec["stopped"] == ("patience" if st.stop else "max_epochs")
    if st.stop:  # it stopped exactly when the rule said so, not later
        assert not early_stop(rates[:-1], 2).stop
    # the saved weights are the best epoch's: the same as a fixed run of that many epochs
    fixed = train(toy, tmp_path / "fixed", epochs=rec["best_epoch"], **kw)
    assert all(torch.equal(a["state"][k], fixed["state"][k]) for k in a["state"])
    assert "early_stopping" not in fixed and "early_stopping" not in fixed["setup"]  # the default run's setup unchanged
    saved = json.loads((tmp_path / "a" / "history.json").read_text())
    assert saved["early_stopping"] == rec
    # the geometry report's network table reads the history up to the epoch the weights are from
    from repro.analyses.geometry import network_histories

    h = network_histories({"d0": str(tmp_path / "a" / "model.pt"), "fixed": str(tmp_path / "fixed" / "model.pt")})
    assert [r["epoch"] for r in h["d0"]] == list(range(1, rec["best_epoch"] + 1))
    assert len(h["fixed"]) == rec["best_epoch"]
    # interrupted after 2 epochs, resumed: the same bits and the same record
    train(toy, tmp_path / "b", epochs=2, patience=2, **kw)
    b = train(toy, tmp_path / "b", epochs=6, patience=2, **kw)
    assert b["early_stopping"] == rec
    assert all(torch.equal(a["state"][k], b["state"][k]) for k in a["state"])
    # asked again, nothing is trained: the record is read off the checkpoint
    c = train(toy, tmp_path / "b", epochs=6, patience=2, **kw)
    assert c["early_stopping"] == rec and len(c["history"]) == len(hist)
    # a checkpoint of a run without early stopping is another setup
    with pytest.raises(ReproError, match="another setup"):
        train(toy, tmp_path / "fixed", epochs=6, patience=2, **kw)


def test_repro_surrogate_train_with_patience(toy, tmp_path, capsys):
    out = tmp_path / "net"
    rc = main(["surrogate", "train", "--data", str(toy), "--out", str(out), "--config", json.dumps(TINY.to_dict()),
               "--epochs", "2", "--patience", "1", "--device", "cpu"])
    assert rc == 0 and (out / "model.pt").is_file()
    rec = json.loads((out / "history.json").read_text())["early_stopping"]
    assert rec["max_epochs"] == 2 and rec["patience"] == 1 and 1 <= rec["epochs_run"] <= 2
    assert main(["surrogate", "train", "--data", str(toy), "--out", str(tmp_path / "other"), "--config", "huge",
                 "--epochs", "2", "--patience", "1"]) == 2
    assert "TiramisuConfig" in capsys.readouterr().err
