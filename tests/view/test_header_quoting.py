"""A parameters path with a space survives the log header.

The runtime wrote ``# gains_provenance: ... params=my bike.yaml ...`` unquoted and the
replay read ``params=my``: "ridden with parameters my, which is not here", the wrong
bike drawn. Now the header quotes such values (ev3bike.onboard.log.pairs) and the
replay reads them back with the writer's own reader (parse_pairs).
"""
import io
import os
import shutil

from ev3bike.cli import main
from ev3bike.onboard.log import pairs, parse_pairs
from ev3bike.onboard.main import main as ride_main
from ev3bike.physics.params import DATA_DIR


def test_pairs_round_trip_spaces_quotes_and_equals():
    items = [("params", "my bike.yaml"), ("tool", "ev3bike 0.1.0"), ("q", 'a "b" \\ c'), ("e", ""), ("x", "a=b"),
             ("plain", "lego")]
    text = pairs(items)
    assert "plain=lego" in text and 'params="my bike.yaml"' in text
    assert parse_pairs(text) == dict(items)
    assert parse_pairs("reason=obstacle fault=0") == {"reason": "obstacle", "fault": "0"}   # older logs


def test_the_replay_draws_the_bike_from_a_path_with_a_space(tmp_path, capsys):
    bike = tmp_path / "my bike.yaml"
    shutil.copy(os.path.join(DATA_DIR, "lego.yaml"), str(bike))
    gains = str(tmp_path / "g.yaml")
    assert main(["design", str(bike), "--speed", "0.531", "--out", gains]) == 0
    logs = tmp_path / "logs"
    ride_main(["--once", "--backend", "fake", "--gains", gains, "--time-limit", "5", "--log-dir", str(logs)],
              out=io.StringIO(), err=io.StringIO(), stdin=io.StringIO(""))
    (log,) = [str(p) for p in logs.iterdir()]
    header = open(log).read().split("\ntick,")[0]
    assert 'params="%s"' % bike in header
    capsys.readouterr()
    assert main(["view", log, "--out", str(tmp_path / "r.html")]) == 0
    out, err = capsys.readouterr()
    assert "not here" not in err and "note" not in err and "warning" not in err, err
    assert "bike %s ->" % bike in out
