"""Study files and reports without Dask (issue 11): grid expansion, content-hash keys, the
shipped study files, and the report's medians and paired differences recomputed here from
rows the test makes up."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import yaml
from aps_study.report import analyse, embed, markdown
from aps_study.spec import StudyError, expand, load_study
from conftest import ROOT


def _doc(**kw) -> dict:
    return {"name": "t", "model": "linear", "system": str(ROOT / "offline/configs/paper.yaml"),
            "scenario": str(ROOT / "scenarios/paper_day.yaml"),
            "policies": ["periodic", "self-triggered"], **kw}


def test_grid_is_the_product_of_the_axes():
    s = expand(_doc(days=[1, 0.5], seeds=[1, 2, 3], controller={"tail_steps": [0, 2]}), ROOT)
    assert len(s.tasks) == 2 * 2 * 3 * 2
    combos = {(t["policy"], t["days"], t["seed"], t["controller"]["tail_steps"])
              for t in s.tasks}
    assert combos == set(itertools.product(["periodic", "self-triggered"], [1.0, 0.5],
                                           [1, 2, 3], [0, 2]))
    assert {t["steps"] for t in s.tasks} == {288, 144}
    assert len({t["key"] for t in s.tasks}) == len(s.tasks)


def test_key_is_a_content_hash(tmp_path):
    a = expand(_doc(seeds=[1]), ROOT).tasks
    assert [t["key"] for t in expand(_doc(seeds=[1]), ROOT).tasks] == [t["key"] for t in a]
    # A copy under another name: the file name is a column of the task, so other keys ...
    copy = tmp_path / "other_name.yaml"
    copy.write_text((ROOT / "scenarios/paper_day.yaml").read_text())
    b = expand(_doc(seeds=[1], scenario=str(copy)), ROOT).tasks
    assert not {t["key"] for t in b} & {t["key"] for t in a}
    # ... and one changed byte of the scenario changes every key.
    copy.write_text((ROOT / "scenarios/paper_day.yaml").read_text() + "\n# changed\n")
    c = expand(_doc(seeds=[1], scenario=str(copy)), ROOT).tasks
    assert not {t["key"] for t in c} & {t["key"] for t in b}


def test_loss_axis_makes_one_fault_file_per_level():
    s = expand(_doc(graph=True, loss=[0, 0.2], seeds=[3]), ROOT)
    assert len(s.tasks) == 4
    for t in s.tasks:
        doc = yaml.safe_load(t["files"]["fault"])
        assert doc["seed"] == 3
        assert {v["loss"] for v in doc["links"].values()} == {t["loss"]}
        assert len(doc["links"]) == 3


@pytest.mark.parametrize("name", ["cohort_day", "cohort_week", "loss_sweep"])
def test_shipped_study_files_load(name):
    s = load_study(ROOT / "studies" / f"{name}.yaml")
    n_pat = {"cohort_day": 30, "cohort_week": 30, "loss_sweep": 1}[name]
    n = {"cohort_day": 3, "cohort_week": 3, "loss_sweep": 3 * 3 * 6}[name]
    assert len(s.tasks) == n_pat * n


def test_clinical_controller_settings_are_checked():
    doc = {"name": "c", "model": "clinical", "scenario": str(ROOT / "scenarios/patient_week.yaml"),
           "patients": ["adult#001"], "policies": ["periodic"], "controller": {"q_lo": 5}}
    assert len(expand(doc, ROOT).tasks) == 1
    with pytest.raises(StudyError, match="ClinicalSettings"):
        expand({**doc, "controller": {"no_such": 1}}, ROOT)


def test_report_medians_and_paired_differences():
    rng = np.random.default_rng(7)
    rows = []
    for p, pol, loss in itertools.product(range(5), ["periodic", "self-triggered"], [0.0, 0.1]):
        rows.append({"key": f"{p}{pol}{loss}", "policy": pol, "patient": f"adult#00{p}",
                     "seed": 1, "loss": loss, "days": 1.0, "status": "ok",
                     "run_wall_s": rng.uniform(), "tir_70_180_pct": rng.uniform(40, 90),
                     "transmissions": int(rng.integers(50, 288))})
    rows.append({"key": "bad", "policy": "periodic", "patient": "adult#009", "seed": 1,
                 "loss": 0.0, "days": 1.0, "status": "failed", "error": "ValueError: x"})
    a = analyse(rows, "periodic", ["periodic", "self-triggered"])
    assert a["axes"] == ["loss"] and a["n_failed"] == 1
    assert set(a["metrics"]) == {"tir_70_180_pct", "transmissions"}
    ok = [r for r in rows if r["status"] == "ok"]
    for m in a["medians"]:
        sel = [r for r in ok if r["policy"] == m["policy"] and r["loss"] == m["group"]["loss"]]
        assert m["n"] == 5
        assert m["tir_70_180_pct"] == pytest.approx(np.median([r["tir_70_180_pct"]
                                                               for r in sel]))
    for d in a["paired"]:
        diffs = []
        for p in range(5):
            def pick(pol, p=p, d=d):
                return next(r for r in ok if r["policy"] == pol and r["loss"] ==
                            d["group"]["loss"] and r["patient"] == f"adult#00{p}")
            diffs.append(pick("self-triggered")["tir_70_180_pct"]
                         - pick("periodic")["tir_70_180_pct"])
        assert d["tir_70_180_pct"]["median_diff"] == pytest.approx(np.median(diffs))
        assert d["tir_70_180_pct"]["worse"] == sum(x < 0 for x in diffs)
        assert d["tir_70_180_pct"]["better"] == sum(x > 0 for x in diffs)
    md = markdown(a, "t", "aps-study run t.yaml")
    assert "ValueError: x" in md


def test_embed_replaces_only_the_marked_block(tmp_path):
    doc = tmp_path / "d.md"
    doc.write_text("intro\n<!-- study:t:begin -->\nold\n<!-- study:t:end -->\noutro\n")
    embed("# title\n## Medians\n| a |\n", "t", doc)
    assert doc.read_text() == ("intro\n<!-- study:t:begin -->\n**Medians**\n| a |\n"
                               "<!-- study:t:end -->\noutro\n")
