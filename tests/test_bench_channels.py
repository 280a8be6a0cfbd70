"""The channel cross-validation's and the rate table's arithmetic, and their bad input."""
from collections import Counter

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from testbed.benchmarks import channels, ns3_rates


def test_packet_figures_pool_the_copies_and_name_the_reasons(tmp_path):
    rows = {"receiver": [1, 2, 1, -1, 0], "outcome": ["delivered", "lost:phy-txing", "delivered",
                                                     "dropped:tail-drop", "delivered"],
            "due": [3, 3, 9, -1, 4], "queued": [3, 3, 4, 5, 4]}
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    pq.write_table(pa.table(rows), a)
    pq.write_table(pa.table({k: v[:2] for k, v in rows.items()}), b)
    f = channels.packet_figures([a, b])
    assert f["copies"] == 6 and f["delivered"] == pytest.approx(4 / 6)
    assert f["lost"] == 2 and f["dropped"] == 1 and f["latency_median"] == 0
    assert f["reasons"] == Counter({"lost:phy-txing": 2, "dropped:tail-drop": 1})
    assert channels.reasons_text(f["reasons"]) == "phy-txing 2, tail-drop 1"
    assert channels.reasons_text(Counter()) == "none"


def test_cases_and_seeds_parse():
    assert channels.parse_cases("raw:2, semantic:6") == [("raw", 2), ("semantic", 6)]
    assert channels.parse_seeds("0,3") == [0, 3]
    for bad in ("raw", "raw:0", "oracle:2", "raw:13"):
        with pytest.raises(ValueError):
            channels.parse_cases(bad)
    for bad in ("", "1,1", "-1", "a"):
        with pytest.raises(ValueError):
            channels.parse_seeds(bad)


@pytest.mark.parametrize("argv", [["--out", "X", "--cases", "raw:99"], ["--out", "X", "--seeds", "1,1"],
                                  ["--out", "X", "--steps", "0"], ["--out", "X", "--backends", "wifi"],
                                  ["--out", "X", "--set", "channel.nope=1"]])
def test_bad_channels_arguments_are_one_line_and_exit_2(tmp_path, capsys, argv):
    argv = [str(tmp_path / "o") if a == "X" else a for a in argv]
    with pytest.raises(SystemExit) as e:
        channels.main(argv)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and "\n" not in err and err.startswith("channels:")
    assert not (tmp_path / "o").exists()


def test_rates_table_refuses_a_folder_that_is_not_a_sweep(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        ns3_rates.main([str(tmp_path)])
    assert e.value.code == 2 and "usage" in capsys.readouterr().err


def test_rates_sort_by_bit_rate():
    names = ["DsssRate11Mbps", "DsssRate1Mbps", "DsssRate5_5Mbps", "DsssRate2Mbps"]
    assert sorted(names, key=ns3_rates._order) == ["DsssRate1Mbps", "DsssRate2Mbps", "DsssRate5_5Mbps",
                                                    "DsssRate11Mbps"]
