"""The README's map of the paper's symbols (and its layout) names files that exist."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_path_the_readme_names_exists() -> None:
    text = (ROOT / "README.md").read_text()
    paths = set(re.findall(r"`((?:src|training|tests|benchmarks|docs)/[\w./-]+)`", text))
    assert len(paths) >= 10
    table = text.split("## The paper's symbols in the code", 1)[1].split("\n## ", 1)[0]
    for row in table.splitlines()[2:]:  # a bare file name in a row lives beside the row's first path
        named = re.findall(r"`([\w./-]+\.py)`", row)
        if named and "/" in named[0]:
            paths |= {str(Path(named[0]).parent / n) for n in named[1:] if "/" not in n}
    missing = sorted(p for p in paths if not (ROOT / p).exists())
    assert not missing, missing
