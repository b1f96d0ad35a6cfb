"""The documentation's results pages are what ``scripts/docs_results.py`` writes from the committed
``results/`` folders, every folder a page cites exists, and every folder says where it came from.

The strict site build (broken links and anchors fail) is ``make test``'s ``mkdocs build --strict``.
The charts' PNG bytes are not compared (they depend on the installed matplotlib and fonts): every
chart a page shows must exist.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
STATUSES = ("current", "superseded", "historical")
CITED = re.compile(r"(?<![\w/.])results/([A-Za-z0-9_]+)(?![\w.]*\.md)")  # a folder, not a page of this site


def _script():
    spec = importlib.util.spec_from_file_location("docs_results", ROOT / "scripts" / "docs_results.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def generated() -> dict[str, str]:
    return _script().pages(ROOT)


def test_committed_results_pages_equal_the_regenerated_ones(generated):
    out = DOCS / "results"
    stale = [name for name, text in generated.items()
             if not (out / name).is_file() or (out / name).read_text(encoding="utf-8") != text]
    assert stale == [], f"run `python scripts/docs_results.py` and commit: {stale}"
    by_hand = sorted(p.name for p in out.glob("*.md") if p.name not in generated)
    assert by_hand == [], f"pages under docs/results not written by the script: {by_hand}"


def test_every_chart_a_results_page_shows_exists(generated):
    charts = [m for text in generated.values() for m in re.findall(r"\]\((img/[^)]+\.png)\)", text)]
    assert charts
    assert [c for c in charts if not (DOCS / "results" / c).is_file()] == []


def test_every_results_folder_a_page_cites_exists():
    pages = [ROOT / "README.md", *DOCS.rglob("*.md")]
    cited = {(p.relative_to(ROOT), name) for p in pages for name in CITED.findall(p.read_text(encoding="utf-8"))}
    assert len(cited) > 20
    assert sorted((str(p), n) for p, n in cited if not (ROOT / "results" / n).is_dir()) == []


def test_every_results_folder_says_which_code_and_critic_made_it():
    prov = _script().provenance
    for folder in sorted(p for p in (ROOT / "results").iterdir() if p.is_dir()):
        fields = prov(folder)
        assert fields.get("Status") in STATUSES, folder
        assert re.search(r"commit [0-9a-f]{7}", fields.get("Made by", "")), folder
        assert fields.get("Critic") and fields.get("Command"), folder


def test_runs_made_before_the_dense_grasp_skill_are_marked_historical():
    prov = _script().provenance
    for name in ("delete", "delete_her_oracle", "ycb_delete", "ycb_physical"):
        fields = prov(ROOT / "results" / name)
        assert fields["Status"] == "historical" and "dense-clutter grasp skill" in fields["Note"], name
    index = (DOCS / "results" / "index.md").read_text(encoding="utf-8")
    assert "| [`delete`](delete.md) | historical |" in index


def test_a_changed_result_makes_its_page_stale(tmp_path, generated):
    """The check can fail: a doctored trial in a copy of a folder changes the page written from it."""
    import json
    import shutil

    mod = _script()
    (tmp_path / "results").mkdir()
    shutil.copytree(ROOT / "results" / "physical_set_b", tmp_path / "results" / "physical_set_b")
    path = tmp_path / "results" / "physical_set_b" / "results.json"
    data = json.loads(path.read_text())
    data["trials"][0]["disturbance_m"] += 0.3
    path.write_text(json.dumps(data))
    assert mod.folder_page("physical_set_b", tmp_path) != generated["physical_set_b.md"]


def test_the_robustness_page_counts_the_bad_input_cases():
    from tests import test_cli_bad_input as bad

    counts = bad.counts()
    text = (DOCS / "robustness.md").read_text(encoding="utf-8")
    said = " ".join(text.split())
    listed = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    assert f"**{len(bad.CASES)} invocations over {len(counts)} sub-commands** ({listed} —" in said


def test_every_link_of_the_readme_resolves():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    links = [t for t in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text) if not t.startswith("http")]
    assert len(links) > 10
    assert [t for t in links if not (ROOT / t).exists()] == []
