"""Studies end to end on rendered bonds: table, summary, report, resume, failures, sweeps."""

import json
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from grasp.params import GraspParams
from recon.params import DetectConfig, PreprocessConfig
from workbench.cli import main
from workbench.study.run import run_study
from workbench.study.table import NAMES

CASES = ("legal", "legal", "legal", "triple", "legal")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Five half-size bonds (four legal, two of them graspable with Table I, one triple)."""
    from workbench.synth.dataset import synth_dataset

    return synth_dataset(tmp_path_factory.mktemp("ds") / "ds", n=5, seed=20, scale=0.5, cases=CASES)


@pytest.fixture(scope="module")
def study(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "study"
    assert main(["study", str(dataset.parent), "--out", str(out)]) == 0
    return out


def _study(dataset, out):
    return run_study(
        dataset, out, config=DetectConfig(), preprocess=PreprocessConfig(), grasp=GraspParams()
    )


def test_the_table_has_a_row_per_bond_and_agrees_with_the_results(study, dataset):
    table = pq.read_table(study / "bonds.parquet")
    assert table.column_names == list(NAMES)
    rows = table.to_pylist()
    assert [r["id"] for r in rows] == ["b0001", "b0002", "b0003", "b0004", "b0005"]
    for row in rows:
        result = json.loads((study / "results" / f"{row['id']}.json").read_text())
        assert (row["legal"], row["graspable"], row["reason"]) == (
            result["legal"],
            result["graspable"],
            result["reason"],
        )
        assert row["total_s"] == result["timing_s"]["total"]
        if not row["legal"]:  # morphology and plan are null where the bond is not legal
            assert row["fiber_a_length_um"] is None and row["crossing_angle_deg"] is None
            continue
        a = np.asarray(result["fibers"]["A"])
        assert row["fiber_a_length_um"] == pytest.approx(
            np.linalg.norm(np.diff(a, axis=0), axis=1).sum()
        )
        assert 0.0 < row["crossing_angle_deg"] <= 90.0
        assert row["T_star"] >= 30 and row["truth_legal"] is True
        if row["graspable"]:
            assert row["alpha_deg"] == pytest.approx(np.degrees(result["alpha_rad"]))
            assert row["beta1_deg"] == pytest.approx(result["grasp"]["beta_deg"][0])
            slack = result["grasp"]["slack"]
            assert row["slack_condition_5_deg"] == slack["condition_5_deg"] >= 0.0
        # the synthetic ribbons are 20-40 µm wide and the bonds' geometry is measured
        assert 10.0 < row["fiber_a_width_um"] < 50.0
        assert abs(row["crossing_angle_err_deg"]) < 10.0
        assert abs(row["fiber_a_length_err_um"]) < 0.05 * row["fiber_a_length_um"]
    csv_lines = (study / "bonds.csv").read_text().splitlines()
    assert len(csv_lines) == 6 and csv_lines[0].split(",")[0] == '"id"'


def test_summary_counts_outcomes_and_spreads_every_numeric_column(study):
    summary = json.loads((study / "summary.json").read_text())
    rows = pq.read_table(study / "bonds.parquet").to_pylist()
    assert summary["bonds"] == 5 and sum(summary["outcomes"].values()) == 5
    legal = [r for r in rows if r["legal"]]
    assert summary["yield"] == sum(bool(r["graspable"]) for r in legal) / len(legal)
    angles = np.array([r["crossing_angle_deg"] for r in legal])
    spread = summary["columns"]["crossing_angle_deg"]
    assert spread["n"] == len(legal) and spread["unit"] == "deg"
    assert spread["median"] == pytest.approx(np.median(angles))
    assert spread["std"] == pytest.approx(np.std(angles, ddof=1))


def test_report_embeds_every_plot_and_needs_no_other_file(study):
    page = (study / "report.html").read_text()
    plots = sorted((study / "plots").glob("*.png"))
    assert len(plots) == 7
    assert page.count('src="data:image/png;base64,') == len(plots)
    assert "http" not in page and "<script" not in page  # nothing fetched, nothing run
    assert "b0005" in page and "yield" in page


def test_a_resumed_study_redoes_nothing_finished(study, dataset, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(study, out)
    stamps = {p: p.stat().st_mtime_ns for p in (out / "results").glob("*.json")}
    again = _study(dataset, out)
    assert (again.studied, again.reused) == (0, 5)
    assert {p: p.stat().st_mtime_ns for p in (out / "results").glob("*.json")} == stamps
    # a bond whose result is missing (an interrupted run) is the only one redone
    (out / "results" / "b0003.json").unlink()
    again = _study(dataset, out)
    assert (again.studied, again.reused) == (1, 4)
    changed = {p for p, t in stamps.items() if p.stat().st_mtime_ns != t}
    assert changed == {out / "results" / "b0003.json"}
    timings = [n for n in NAMES if n.endswith("_s")]
    assert (
        pq.read_table(out / "bonds.parquet")
        .drop(timings)
        .equals(pq.read_table(study / "bonds.parquet").drop(timings))
    )


def test_two_dask_workers_give_the_serial_table_but_for_timings(study, dataset, tmp_path):
    out = tmp_path / "dask"
    code = main(["study", str(dataset.parent), "--out", str(out), "--scheduler", "local",
                 "--workers", "2"])  # fmt: skip
    assert code == 0
    timings = [n for n in NAMES if n.endswith("_s")]
    serial = pq.read_table(study / "bonds.parquet")
    dask = pq.read_table(out / "bonds.parquet")
    assert dask.drop(timings).equals(serial.drop(timings))
    for bond in ("b0001", "b0005"):  # and the result files, field by field
        a = json.loads((study / "results" / f"{bond}.json").read_text())
        b = json.loads((out / "results" / f"{bond}.json").read_text())
        for doc in (a, b):
            doc.pop("timing_s")
            doc.pop("provenance")
            for name in timings:
                doc["study_row"].pop(name)
        assert a == b


def test_a_corrupt_image_becomes_a_failed_row_and_the_study_goes_on(dataset, tmp_path, capsys):
    data = tmp_path / "ds"
    shutil.copytree(dataset.parent, data)
    c2 = data / "b0002" / "c2.png"
    c2.write_bytes(c2.read_bytes()[:2000])  # truncated mid-stream
    out = tmp_path / "study"
    assert main(["study", str(data), "--out", str(out)]) == 1
    assert "report.html" in capsys.readouterr().out
    rows = {r["id"]: r for r in pq.read_table(out / "bonds.parquet").to_pylist()}
    assert "c2.png" in rows["b0002"]["error"] and rows["b0002"]["legal"] is None
    assert not (out / "results" / "b0002.json").exists()
    assert {p.name for p in (out / "results").iterdir()} == {f"b000{i}.json" for i in (1, 3, 4, 5)}
    assert all(
        rows[i]["error"] is None and rows[i]["legal"] is not None for i in rows if i != "b0002"
    )
    assert json.loads((out / "summary.json").read_text())["outcomes"]["error"] == 1


def test_the_sweeps_table_i_row_equals_the_plain_studys_yield(study, dataset, tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main(
        [
            "sweep-params",
            str(dataset.parent),
            "--grid",
            "d_a_um=300,500",
            "gamma_deg=20,30",
            "--out",
            str(out),
            "--study",
            str(study),
        ]
    )
    assert code == 0
    rows = pq.read_table(out / "sweep.parquet").to_pylist()
    assert len(rows) == 4
    table_i = [r for r in rows if r["table_i"]]
    assert len(table_i) == 1 and (table_i[0]["d_a_um"], table_i[0]["gamma_deg"]) == (500, 30)
    summary = json.loads((study / "summary.json").read_text())
    assert table_i[0]["yield"] == summary["yield"]
    assert table_i[0]["graspable"] == summary["graspable"]
    # weaker thresholds never plan fewer bonds: d_a 300 accepts all that d_a 500 does
    by = {(r["d_a_um"], r["gamma_deg"]): r for r in rows}
    assert by[(300, 30)]["graspable"] >= by[(500, 30)]["graspable"]
    assert (out / "plots" / "yield_vs_error_rate.png").stat().st_size > 10_000
    assert any(r["pareto"] for r in rows)
