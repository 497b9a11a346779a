"""The documents the code cites are in the repository and say what is cited
(docs/design.md, "Principles the code keeps"): every `docs/<name>.md,
"Section"` in the sources names a heading of that document, every docs/ file
named exists, no code comment points outside the repository (../shared, the
team handbook), and none carries patch notes or machine names.  The map
(docs/design.md) stays a map: at most ~200 lines.

These are checks of text, not of splatd; they run once (not again under the
sanitizers)."""
import os
import re
import subprocess

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
SOURCE_DIRS = ("server", "client", "proto", "shared", "tests", "tools", "docs")
CODE_DIRS = ("server", "client", "proto", "shared")
# docs/x.md, "Heading" -- the comma optional, the quote possibly on the next
# line of a comment (a leading `*` or `#`).
CITATION = re.compile(r'docs/([\w.-]+\.md),?\s*(?:[*#]\s*)?"([^"]+)"')
DOC_NAME = re.compile(r'\bdocs/([\w.-]+\.(?:md|1|png))')


def _tracked(dirs, top=True):
    out = subprocess.check_output(["git", "ls-files", "--"] + list(dirs), cwd=REPO, text=True)
    files = [f for f in out.split("\n") if f]
    files += ["Makefile", "README.md"] if top else []
    return [f for f in files if os.path.isfile(os.path.join(REPO, f))
            and f != "tests/e2e/test_doc_citations.py"
            and not f.startswith(("tests/golden/", "tests/fuzz/corpus/", "tests/fuzz/crashes/"))
            and os.path.splitext(f)[1] in ("", ".c", ".h", ".py", ".md", ".sh", ".supp", ".1")]


def _read(f):
    with open(os.path.join(REPO, f), errors="replace") as fh:
        return fh.read()


def _norm(text):
    return re.sub(r"\s*[*#]\s+|\s+", " ", text).strip().lower()


def _headings(doc):
    heads = []
    for line in _read(os.path.join("docs", doc)).split("\n"):
        m = re.match(r"#+\s+(.*)", line)
        if m:
            heads.append(_norm(m.group(1)))
    return heads


def test_every_cited_section_exists():
    cache = {}
    bad = []
    count = 0
    for f in _tracked(SOURCE_DIRS):
        for doc, section in CITATION.findall(_read(f)):
            count += 1
            path = os.path.join(REPO, "docs", doc)
            if not os.path.isfile(path):
                bad.append("%s: docs/%s does not exist" % (f, doc))
                continue
            heads = cache.setdefault(doc, _headings(doc))
            want = _norm(section)
            if not any(h.startswith(want) for h in heads):
                bad.append('%s: docs/%s has no section "%s"' % (f, doc, section))
    assert count >= 40, count   # the sources do cite: the pattern still finds them
    assert not bad, "\n".join(bad)


def test_every_named_document_exists():
    bad = ["%s: docs/%s" % (f, name) for f in _tracked(SOURCE_DIRS)
           for name in DOC_NAME.findall(_read(f))
           if not os.path.isfile(os.path.join(REPO, "docs", name))]
    assert not bad, "\n".join(bad)


def test_code_cites_nothing_outside_the_repository():
    outside = re.compile(r"\.\./shared|\bDESIGN\.md|\bPROTOCOL\.md|\bSTYLE\.md")
    notes = re.compile(r"\(Added:|\b\d-core\b|\bthis VM\b|\bthe VM\b")
    bad = []
    for f in _tracked(CODE_DIRS, top=False):
        for n, line in enumerate(_read(f).split("\n"), 1):
            if outside.search(line) or notes.search(line):
                bad.append("%s:%d: %s" % (f, n, line.strip()))
    assert not bad, "\n".join(bad)


def test_the_map_is_a_map():
    lines = _read("docs/design.md").split("\n")
    assert len(lines) <= 200, len(lines)
    # It links every document in docs/ that it is the map of.
    text = "\n".join(lines)
    for name in sorted(os.listdir(os.path.join(REPO, "docs"))):
        if name.endswith(".md") and name != "design.md":
            assert "(%s)" % name in text, name


for _fn in (test_every_cited_section_exists, test_every_named_document_exists,
            test_code_cites_nothing_outside_the_repository, test_the_map_is_a_map):
    _fn.skip_sanitized = True
