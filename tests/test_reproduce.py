"""`pwlsim reproduce`: the main job writes the report with every paper number beside pwlsim's."""

import json

import pytest

from pwlsim.cli import main

PAPER_NUMBERS = ["94.62", "89.35", "83.44", "73.31", "5.27", "10.13", "45.93"]


def test_reproduce_quick_writes_the_report(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    for f in ("REPORT.md", "fig5.png", "fig7.png", "table4.md", "table4.json", "fig5.json"):
        assert (out / f).exists(), f
    text = (out / "REPORT.md").read_text()
    for number in PAPER_NUMBERS:
        assert number in text, number
    # pwlsim's column holds the studies' own results (their JSON files, written by them)
    rows = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[2:4]] for ln in text.splitlines()
            if ln.startswith("| Fig.") or ln.startswith("| Table 4") or ln.startswith("| improvement")}
    t4 = json.loads((out / "table4.json").read_text())
    for cyc in ("highway", "urban"):
        for s in ("dual_inverter", "conventional"):
            assert rows[f"Table 4: {cyc}, {s.replace('_', ' ')}"] == [f"{t4['paper'][cyc][s]:.2f} %", f"{t4[cyc][s]:.2f} %"]
        imp = t4[cyc]["dual_inverter"] - t4[cyc]["conventional"]
        assert rows[f"improvement, {cyc}"][1] == f"{imp:.2f} pp"
    f5 = json.loads((out / "fig5.json").read_text())
    assert rows["Fig. 5: phase-voltage levels, conventional"] == ["5", str(f5["conventional"]["voltage_levels"])]
    assert f5["conventional"]["voltage_levels"] == 5  # a two-level inverter's phase voltage
    tr = json.loads((out / "fig6.json").read_text())["total_ratio"]
    assert rows["Fig. 6: conventional losses above dual"][1].startswith(f"{100 * (tr['simulated'] - 1):.2f} % simulated")
    # one statement per Table 4 number, as sentences
    statements = [ln for ln in text.splitlines() if ln.startswith("- **")]
    assert len(statements) == 4 and all("Paper" in ln and "{" not in ln for ln in statements)


@pytest.mark.parametrize(
    "edit, key",
    [
        ("unknown_key = 1\n", "unknown_key"),
        ("NEG_L", "L_boost"),
        ("BIG_P", "P_fc"),
    ],
)
def test_reproduce_bad_scenario_one_line_exit_2(tmp_path, capsys, edit, key):
    from pwlsim._paths import bundled_file

    text = bundled_file("paper_scenario.toml").read_text()
    if edit == "NEG_L":
        import re

        text, n = re.subn(r"(?m)^L_boost\s*=\s*[^#\n]+", "L_boost = -0.3e-3 ", text)
        assert n == 1
    elif edit == "BIG_P":
        import re

        text, n = re.subn(r"(?m)^P_fc\s*=\s*[^#\n]+", "P_fc = 90e3 ", text)
        assert n == 1
    else:
        text = edit + text
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    out = tmp_path / "o"
    code = main(["reproduce", "--quick", "--scenario", str(bad), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and key in err
    assert not (out / "REPORT.md").exists()
