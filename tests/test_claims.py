"""The results pages' claims tables are the command's output on the committed files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from looking.analysis.claims import claims_markdown, compute_claims, verdict

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_the_cpu_paper_claims_table_is_recomputed_from_the_committed_files():
    page = (DOCS / "results-cpu-paper.md").read_text()
    committed = page.split("<!-- claims: begin -->\n", 1)[1].split("<!-- claims: end -->", 1)[0]
    assert claims_markdown(compute_claims(DOCS / "results" / "cpu-paper" / "claims.json")) == committed


def test_verdicts_count_only_tested_units_and_a_refused_pair_is_no_result():
    held, failed, refused = ({"holds": True, "evidence": "recomputed"}, {"holds": False, "evidence": "read"}, {"holds": False, "evidence": "refused"})
    assert verdict([held, held, refused]) == "**holds**"
    assert verdict([failed, refused]) == "**does not hold**"
    assert verdict([held, failed, failed]) == "holds on 1 of 3"
    assert verdict([refused]).startswith("**not tested**")


def test_a_claim_recomputes_a_table_step_from_episodes_and_refuses_other_episodes(tmp_path):
    """A Table 1 step from two rows' per-episode end L: paired on equal digests, refused on
    one differing digest; a bad manifest gets a clear error."""
    def row(method, end_l, digests):
        return {"method": method, "camera": "foveal", "seed": 1, "per_target": {"t": {"end_L": end_l, "hand_digest": digests}}}

    (tmp_path / "s1").mkdir()
    (tmp_path / "s1" / "blind.json").write_text(json.dumps(row("blind", [3.0, 3.2, 3.1, 3.3], [1.0, 2.0, 3.0, 4.0])))
    (tmp_path / "s1" / "random.json").write_text(json.dumps(row("random", [2.0, 2.1, 2.0, 2.2], [1.0, 2.0, 3.0, 4.0])))
    claim = {"claim": "Random < Blind", "kind": "table1_step", "upper": "blind", "lower": "random", "dirs": ["s1"], "targets": ["t"], "unit": "pairs"}
    (tmp_path / "claims.json").write_text(json.dumps({"claims": [claim]}))
    (result,) = compute_claims(tmp_path / "claims.json")["claims"]
    assert result["verdict"] == "**holds**" and result["units"][0]["test"]["n"] == 4
    (tmp_path / "s1" / "random.json").write_text(json.dumps(row("random", [2.0, 2.1, 2.0, 2.2], [1.0, 2.0, 3.0, 4.5])))
    (result,) = compute_claims(tmp_path / "claims.json")["claims"]
    assert result["units"][0]["evidence"] == "refused" and "differ in 1 of 4" in result["units"][0]["why"]
    (tmp_path / "claims.json").write_text(json.dumps({"claims": [{**claim, "kind": "vibes"}]}))
    with pytest.raises(ValueError, match="has kind 'vibes'"):
        compute_claims(tmp_path / "claims.json")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        compute_claims(tmp_path / "none.json")
