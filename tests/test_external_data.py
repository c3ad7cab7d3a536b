"""The vendored third-party data is the published data, unchanged, and nothing reads outside the repo."""

from __future__ import annotations

import hashlib
import re

import pytest

EXPECTED = {
    "alpha.csv": "cee295debaa5ca060932ff27bf3bf4d8efebd31fe08a0cf77504513e9faf7a2a",
    "shapes.csv": "4ab4c8aba116fe80832480236568ca7ed12a55857080cf495d0ad1c2bd0a8ea6",
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_vendored_finger_file_has_its_published_hash(finger_data, name):
    """Each file hashes to the sha256 its README gives, and the README gives the same one."""
    digest = hashlib.sha256((finger_data / name).read_bytes()).hexdigest()
    assert digest == EXPECTED[name]
    assert f"`{name}`" in (finger_data / "README.md").read_text()
    assert digest in (finger_data / "README.md").read_text()


def test_vendored_finger_data_is_tracked_and_kept_by_make_clean(repo_root):
    """.gitignore does not hide data/external/, and make clean spares it."""
    ignore = (repo_root / ".gitignore").read_text()
    assert "!/data/external/" in ignore
    clean = (repo_root / "Makefile").read_text().split("\nclean:")[1].split("\n\n")[0]
    assert "! -name external" in clean


def test_nothing_in_the_project_reads_outside_the_repository(repo_root):
    """No source, test, benchmark or Makefile names a path above the checkout (../)."""
    files = [repo_root / "Makefile", repo_root / ".ci" / "run"]
    for folder in ("pipeline", "tests", "benchmarks"):
        files += sorted((repo_root / folder).rglob("*.py"))
    pattern = re.compile(r"\.\./shared|\.parent\s*/\s*\"shared\"|\.\./\.\.")
    offenders = [str(f.relative_to(repo_root)) for f in files if pattern.search(f.read_text())]
    assert offenders == []
