"""The README's results table is the one the committed result files give."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_results_table_is_generated_from_the_result_files():
    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "results.py"), "check"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr


def test_the_readme_stays_a_guide():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 400
    assert text.index("bash scripts/main.sh") < text.index("bash scripts/test.sh") < 1000
