"""The README stays a short entry page whose links and files exist."""

from __future__ import annotations

import re

PAGES = ["rig", "record", "extract", "models", "runtime", "evaluate", "cluster", "serial-protocol"]


def test_readme_is_at_most_250_lines(repo_root):
    """A newcomer reads the README in five minutes: 250 lines at most."""
    assert len((repo_root / "README.md").read_text().splitlines()) <= 250


def test_readme_links_one_page_per_stage(repo_root):
    """The README links every stage page under docs/, and each exists."""
    readme = (repo_root / "README.md").read_text()
    for page in PAGES:
        assert f"(docs/{page}.md)" in readme
        assert (repo_root / "docs" / f"{page}.md").is_file()


def test_relative_links_in_readme_and_docs_point_at_files(repo_root):
    """Every relative link (and image) in the README and docs/ names a file that exists."""
    pages = [repo_root / "README.md", *sorted((repo_root / "docs").glob("*.md"))]
    broken = []
    for page in pages:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            if re.match(r"[a-z]+://|#|mailto:", target):
                continue
            path = (page.parent / target.split("#")[0]).resolve()
            if not path.exists():
                broken.append(f"{page.name}: {target}")
    assert broken == []


def test_readme_examples_write_no_pipeline_output(repo_root):
    """No example in the README or docs exports over a file the pipeline writes."""
    outputs = ["models/ik_bundle.npz", "models/finger_bundle.npz", "data/raw/default.mcap"]
    pages = [repo_root / "README.md", *sorted((repo_root / "docs").glob("*.md"))]
    for page in pages:
        for line in page.read_text().splitlines():
            if line.startswith("$ ") and "softik export" in line:
                assert not any(f"--out {out}" in line for out in outputs), (page.name, line)
