"""bench/reproduce.py with the paper's guidance: one seed of one row, its table line
and its figures (the landing and the tracking run of sitl-vehicle sim, in-process)."""
import subprocess
import sys

from conftest import ROOT


def test_reproduce_one_row_with_the_paper_guidance_writes_its_figures(tmp_path):
    out = tmp_path / "fig"
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "reproduce.py"), "--only", "a",
                        "--first", "1", "--seeds", "1", "--guidance",
                        "configs/guidance_paper.toml", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("| a |"))
    cells = [c.strip() for c in line.split("|")[1:-1]]
    assert cells[2] in ("1/1", "0/1 (timeout)", "0/1 (missed_platform)")
    # the tracking run covers the whole fixed window: its RMS and both errors are there
    assert cells[4] != "-" and cells[5] != "-" and cells[6] != "-"
    assert "--guidance configs/guidance_paper.toml" in r.stdout
    for name in ("claim_a_rows.png", "fig2_landings.png"):
        png = (out / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_a_crash_is_no_touchdown_error():
    """Any contact is a touchdown event; only the landings on the rover give the error."""
    sys.path.insert(0, str(ROOT))
    from bench.reproduce import fmt, summarize

    def m(reason, err):
        return {"exit_reason": reason, "t_request_s": 10.0, "touchdown_horizontal_error_m": err,
                "t_touchdown_s": 13.0}
    crashed = summarize([(m("crashed", 21.9),) * 2, (m("timeout", None),) * 2])
    assert crashed["landed"] == 0 and fmt(crashed["td_cm"]) == "-"
    mixed = summarize([(m("crashed", 0.02),) * 2, (m("landed_on_rover", 0.05),) * 2])
    assert fmt(mixed["td_cm"]) == "5.0 [5.0-5.0]"
