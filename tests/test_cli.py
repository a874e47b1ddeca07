"""The command line (`cislunar-nav`): reproduce, stress and sweep end to end, as users run it."""

import pandas as pd
import pytest

from cislunar_nav import cli, reproduce, trade
from cislunar_nav.simulation import Scenario

SHORT = Scenario.paper(duration=0.02)
BASE = Scenario.paper(duration=0.02)


def test_cli(tmp_path, capsys):
    assert cli.main(["reproduce", "--duration", "0.01", "--out", str(tmp_path), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "gamma" in text and "EKF" in text and (tmp_path / "errors.png").exists()
    # The certified H2 row prints its bound (the H∞ rows have none: "-").
    h2 = next(line for line in text.splitlines() if line.startswith("H2 (certified)"))
    assert "bound [km]" in text and float(h2.split()[-1]) > 0, h2
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\nduration = -1.0\n")
    assert cli.main(["reproduce", "--config", str(bad), "--out", str(tmp_path)]) == 2
    assert "duration" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown filter"):
        reproduce.reproduce(SHORT, filters_to_run=("particle",), progress=False)


def test_command_line(tmp_path, capsys):
    out = tmp_path / "stress"
    code = cli.main(
        ["stress", "--runs", "2", "--duration", "0.01", "--cases", "nominal,dropouts",
         "--out", str(out), "--quiet"]
    )  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "dropouts" in text and "ratio_pos" in text
    table = pd.read_csv(out / "stress.csv")
    assert list(table["case"].unique()) == ["nominal", "dropouts"]
    assert (out / "stress.png").exists()
    assert cli.main(["stress", "--runs", "1", "--cases", "sunburn", "--out", str(out)]) == 2
    assert "unknown stress case 'sunburn'" in capsys.readouterr().err


def test_cli_sweep_end_to_end(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(
        """
[scenario]
duration = 0.02

[sweep]
filters = ["hinf:paper", "ekf"]
n_runs = 5
seed = 4

[sweep.grid]
eta_max_arcsec = [250.0, 500.0]

[designs]
paper = "paper"
""",
        encoding="utf-8",
    )
    out = tmp_path / "out.parquet"
    assert cli.main(["sweep", str(cfg), "--out", str(out), "--runs", "2", "--quiet"]) == 0
    df = trade.read_parquet(out)
    ref = trade.sweep(
        BASE,
        {"eta_max_arcsec": [250.0, 500.0]},
        ["hinf:paper", "ekf"],
        2,
        designs={"paper": trade.synthesize_per_point("paper")},
        seed=4,
    )
    pd.testing.assert_frame_equal(df, ref, check_exact=True)
    text = capsys.readouterr().out
    assert "eta_max_arcsec" in text and "8 rows" in text
    bad = tmp_path / "bad.toml"
    bad.write_text('[sweep]\nfilters = ["ekf"]\nn_runs = 1\n[sweep.grid]\nfoo = [1]\n')
    assert cli.main(["sweep", str(bad), "--out", str(out)]) == 2
    assert "'foo'" in capsys.readouterr().err
    assert cli.main(["sweep", str(tmp_path / "missing.toml"), "--out", str(out)]) == 2
    assert "missing.toml" in capsys.readouterr().err
