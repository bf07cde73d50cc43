"""The book's tested Python blocks run as written (the shell blocks run in
cli/tests/book.rs): in one folder outside the repository, after every
tutorial's `file=NAME` blocks are written there, in the order of SUMMARY.md."""

import os
import pathlib
import re
import subprocess
import sys

from conftest import ROOT

BOOK = ROOT / "docs" / "src"
FENCE = re.compile(r"^```(\S*)(.*)$")


def blocks(text):
    """(line, language, attributes, body) of each fenced block of a page."""
    out, open_block = [], None
    for i, line in enumerate(text.splitlines(), start=1):
        m = FENCE.match(line.strip())
        if open_block is None and m:
            words = [w for w in re.split(r"[ ,]", m.group(1) + " " + m.group(2)) if w]
            open_block = (i, words[0] if words else "", words[1:], [])
        elif open_block is not None and line.strip().startswith("```"):
            out.append((open_block[0], open_block[1], open_block[2], "\n".join(open_block[3]) + "\n"))
            open_block = None
        elif open_block is not None:
            open_block[3].append(line)
    return out


def tutorials():
    summary = (BOOK / "SUMMARY.md").read_text()
    return [BOOK / p for p in re.findall(r"\]\(((?:tutorials|howto)/[^)]+)\)", summary)]


def test_the_tutorials_python_blocks_run(tmp_path):
    env = dict(os.environ)
    env["ASV_CACHE_DIR"] = str(tmp_path / "cache")
    env["ASV_CACHE_TARGET_DIR"] = str(pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")))
    ran = 0
    for page in tutorials():
        all_blocks = blocks(page.read_text())
        for _, _, attrs, body in all_blocks:
            for a in attrs:
                if a.startswith("file="):
                    f = tmp_path / a[len("file="):]
                    f.parent.mkdir(parents=True, exist_ok=True)
                    f.write_text(body)
        for line, lang, attrs, body in all_blocks:
            if lang != "python" or "tested" not in attrs:
                continue
            p = subprocess.run([sys.executable, "-c", body], cwd=tmp_path, env=env, capture_output=True, text=True)
            assert p.returncode == 0, f"{page.name}:{line}: the block failed:\n{body}\n{p.stdout}\n{p.stderr}"
            ran += 1
    assert ran >= 1, "no tested Python block in the tutorials"
