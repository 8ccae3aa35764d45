"""The docs stay navigable: the README is short (issue 15: at most 10 KB), every relative link in the README and
docs/ resolves to a file in the repository (and, with a #fragment, to a heading of that file), and no document points
outside the repository."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]
#: [text](target) links, not images of URLs; a target ends at whitespace or ')'
LINK = re.compile(r'\[[^\]]*\]\(([^)\s]+)\)')


def _anchors(path: Path) -> set:
    """GitHub's heading anchors of a markdown file: lower case, punctuation dropped, spaces to hyphens."""
    out = set()
    fence = False
    for line in path.read_text().splitlines():
        if line.startswith('```'):
            fence = not fence
        m = None if fence else re.match(r'#{1,6} (.*)', line)
        if m:
            slug = re.sub(r'[^\w\- ]', '', m.group(1).strip().lower()).replace(' ', '-')
            out.add(slug)
    return out


def test_readme_is_at_most_10_kb():
    size = len((ROOT / 'README.md').read_bytes())
    assert size <= 10 * 1024, f'README.md is {size} bytes; move detail into docs/'


@pytest.mark.parametrize('doc', DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_link_resolves(doc):
    bad = []
    for target in LINK.findall(doc.read_text()):
        if re.match(r'[a-z]+:', target):          # http(s), mailto: not checked offline
            continue
        file, _, frag = target.partition('#')
        dest = (doc.parent / file).resolve() if file else doc
        if not dest.exists():
            bad.append(f'{target}: no such file')
        elif not dest.is_relative_to(ROOT):
            bad.append(f'{target}: outside the repository')
        elif frag and dest.suffix == '.md' and frag not in _anchors(dest):
            bad.append(f'{target}: no heading #{frag} in {dest.relative_to(ROOT)}')
    assert not bad, f'{doc.relative_to(ROOT)}: ' + '; '.join(bad)


def test_docs_index_lists_every_doc():
    index = (ROOT / 'docs' / 'README.md').read_text()
    for p in DOCS[1:]:
        if p.name != 'README.md':
            assert f']({p.name})' in index, f'docs/README.md does not link {p.name}'


@pytest.mark.parametrize('doc', DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_reference_outside_the_repository(doc):
    text = doc.read_text()
    for word in ('PAPER_NOTES', 'ROS_NOTES', 'PLAN.md', '../shared', '/work/'):
        assert word not in text, f'{doc.relative_to(ROOT)} mentions {word}'
