#!/usr/bin/env python3
"""Checks the repository's Markdown links: every relative link names a file that exists and, with a
#fragment, a heading of that file (GitHub's anchors: lower case, punctuation dropped, spaces to '-').

Usage: tools/check_doc_links.py REPO_ROOT
Reads README.md, BENCHMARK.md, CHANGELOG.md, CONTRIBUTING.md and docs/*.md; prints each broken link as
FILE:LINE: TARGET (why) and exits 1 when there is one. External links (a scheme) are not fetched."""
import pathlib
import re
import sys

LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
FENCE = re.compile(r"^\s*(```|~~~)")


def slug(heading):
    text = re.sub(r"`([^`]*)`", r"\1", heading)  # code spans keep their text
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text)  # links keep their text
    text = text.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)  # GitHub drops punctuation but keeps '-' and '_'
    return text.replace(" ", "-")


def lines_outside_code(path):
    fenced = False
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield number, line


def anchors(path):
    seen = {}
    out = set()
    for _, line in lines_outside_code(path):
        m = HEADING.match(line)
        if not m:
            continue
        base = slug(m.group(2))
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    root = pathlib.Path(sys.argv[1]).resolve()
    pages = [root / n for n in ("README.md", "BENCHMARK.md", "CHANGELOG.md", "CONTRIBUTING.md")]
    pages = [p for p in pages if p.exists()] + sorted((root / "docs").glob("*.md"))
    cache = {}
    broken = 0
    for page in pages:
        for number, line in lines_outside_code(page):
            for target in LINK.findall(re.sub(r"`[^`]*`", "", line)):
                if re.match(r"^[a-z][a-z0-9+.-]*:", target):
                    continue  # http:, https:, mailto:
                file_part, _, fragment = target.partition("#")
                dest = (page.parent / file_part).resolve() if file_part else page
                why = None
                if not dest.exists():
                    why = "no such file"
                elif fragment and dest.suffix == ".md":
                    if dest not in cache:
                        cache[dest] = anchors(dest)
                    if fragment not in cache[dest]:
                        why = "no such heading"
                if why:
                    broken += 1
                    print(f"{page.relative_to(root)}:{number}: {target} ({why})")
    print(f"check_doc_links: {len(pages)} pages, {broken} broken link(s)")
    sys.exit(1 if broken else 0)


if __name__ == "__main__":
    main()
