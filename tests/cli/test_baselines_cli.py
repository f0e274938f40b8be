"""`lhd baselines data|train --quick`, then the trained models planning in `lhd bench`."""
from __future__ import annotations

import json

import pytest

from lhd.cli.main import main


def test_quick_data_and_training_feed_a_bench_run(tmp_path, capsys):
    data, models = tmp_path / "expert", tmp_path / "models"
    assert main(["baselines", "data", "--quick", "--out", str(data)]) == 0
    assert sorted(p.name for p in data.glob("expert-*.npz")) == ["expert-00000.npz", "expert-00001.npz"]
    assert main(["baselines", "train", "--quick", "--robots", "1", "--local-features", "4", "--data", str(data),
                 "--out", str(models / "single")]) == 0
    meta = json.loads((models / "single" / "config.json").read_text())
    assert meta["step"] == 50 and meta["format"] == "lhd-trajectory-checkpoint/1"
    assert meta["train"]["model"]["local_features"] == 4
    # resuming a finished run changes nothing and succeeds
    assert main(["baselines", "train", "--quick", "--robots", "1", "--local-features", "4", "--data", str(data),
                 "--out", str(models / "single"), "--resume"]) == 0
    out = tmp_path / "bench"
    assert main(["bench", "table2", "--methods", "mpd-true,dm-true", "--families", "drop_region", "--robots", "3",
                 "--variants", "1", "--cases", "1", "--cutoff", "20", "--diffusion", str(models),
                 "--out", str(out)]) == 0
    rows = [json.loads(l) for l in (out / "table2.jsonl").read_text().splitlines()]
    by = {r["method"]: r for r in rows}
    assert set(by) == {"mpd-true", "dm-true"}
    assert len(by["mpd-true"]["robot_status"]) == 3                # judged robot by robot
    assert "no 3-robot trajectory model" in json.dumps(by["dm-true"])  # only the single model was trained


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["baselines", "train", "--robots", "4", "--data", str(tmp_path), "--out", str(tmp_path / "m")]) == 2
    assert "needs that team size" in capsys.readouterr().err
    assert main(["baselines", "train", "--robots", "1", "--data", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no expert data" in err


@pytest.mark.parametrize("args, needle", [
    (["train", "--robots", "1", "--steps", "0"], "steps must be >= 1, got 0"),     # a 0 is refused, not read as unset
    (["train", "--robots", "0"], "robots must be >= 1, got 0"),
    (["data", "--layouts", "0"], "layouts must be >= 1, got 0")])
def test_a_zero_setting_is_refused_not_ignored(tmp_path, capsys, args, needle):
    data = ["--data", str(tmp_path / "none")] if args[0] == "train" else []
    assert main(["baselines", *args, *data, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err
