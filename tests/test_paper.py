"""`sc-gym paper --fast` end to end: the figures and every row of REPORT.md (issue 3)."""

import re

import numpy as np
import pytest

import baselines
import sc_gym
from sc_gym.apps.cli import main as cli_main
from sc_gym.apps.paper_runs import PAPER_L


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert cli_main(["paper", "--out", str(out), "--fast"]) == 0
    return out, (out / "REPORT.md").read_text(encoding="utf-8")


def test_figures_written(report):
    out, _ = report
    for i in range(3, 9):
        png = out / f"fig{i}.png"
        assert png.is_file() and png.stat().st_size > 10_000
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_has_every_row(report):
    _, text = report
    # §5.2: eig(M_bar) and L, ours vs the paper's printed values
    assert "eig(M̄), ours" in text
    for v in ("±j", "-2.121000+2.121641j", "+4.000000j", "-4.000000j", "-6.000000"):
        assert v in text
    assert "| paper | " + " | ".join(f"{x:.4f}" for x in PAPER_L) + " |" in text
    model = sc_gym.SliderCrankModel(sc_gym.load_rig())
    Mb, Qb = baselines.linearized_model(model, 2 * np.pi)
    L = baselines.stabilizer_gain(Mb, Qb, [-6, -2.121 + 2.121j, -2.121 - 2.121j, -1 + 1j, -1 - 1j, -1 + 4j, -1 - 4j])
    assert "| ours (g in m, tau units) | " + " | ".join(f"{x:.4f}" for x in L) + " |" in text
    # GMB impulses ours vs 0.4155 / 0.5996
    assert re.search(r"\| speed control \(Fig\. 7\) \| [0-9.]+ \| 0\.4155 \|", text)
    assert re.search(r"\| position control \(Fig\. 8\) \| [0-9.]+ \| 0\.5996 \|", text)
    # Table 1: three rows x two models, with the paper's numbers beside ours
    for label, pdt in (("Constant angular speed (fig6)", ("3.64e-03", "4.02e-03")),
                       ("Constant angular speed control (fig7)", ("4.27e-03", "5.15e-03")),
                       ("Angular position regulation (fig8)", ("3.14e-03", "4.02e-03"))):
        for model_name, dt in zip(("CFM", "CFM + EMC"), pdt):
            row = re.search(rf"\| {re.escape(label)} \| {re.escape(model_name)} \| ([0-9.e+-]+) \| {dt} \|", text)
            assert row, (label, model_name)
            assert 1e-4 < float(row.group(1)) < 1e-1  # a real CFM contact duration in tau
    # one paragraph per figure, the reference-model note, the lab table and the validity table
    for i in range(3, 9):
        assert f"**Fig. {i}** ![fig{i}](fig{i}.png)" in text
    assert "printed" in text and "factored" in text
    for name in baselines.names():
        assert re.search(rf"\| (position|speed) \| {name} \|", text), name
    assert "max ‖G‖/l" in text and "--fast" in text
