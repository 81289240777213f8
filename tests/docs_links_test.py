#!/usr/bin/env python3
"""Checks every relative link and image in README.md, docs/**/*.md and the project's other Markdown files.

Usage: python3 tests/docs_links_test.py [REPO_ROOT]

A relative link must name a file or directory of the repository (inside REPO_ROOT; where
REPO_ROOT is a git work tree, a file git tracks or would track, not an ignored build output),
and a #anchor must name a heading of the target Markdown file (GitHub's slugs). External links
(http, https, mailto) are not fetched, only checked to be well-formed; other schemes are
refused. Links inside fenced code blocks, inline code and HTML comments are not links.

Prints "ok N links", or one "FILE:LINE: broken link TARGET (reason)" per broken link and exits 1.
Standard library only.
"""

import os
import re
import subprocess
import sys
import urllib.parse

FENCE = re.compile(r"^\s*(`{3,}|~{3,})")
ATX = re.compile(r"^ {0,3}(#{1,6})(?:[ \t]+(.*?))?(?:[ \t]+#+)?[ \t]*$")
SETEXT = re.compile(r"^ {0,3}(=+|-+)[ \t]*$")
REFDEF = re.compile(r"^ {0,3}\[([^\]]+)\]:[ \t]*(<[^>]*>|\S+)", re.M)
HTML_ATTR = re.compile(r"<(?:a|img|source)\b[^>]*?\b(?:href|src)\s*=\s*(\"[^\"]*\"|'[^']*')", re.I)
HTML_ID = re.compile(r"<[a-z][^>]*?\b(?:id|name)\s*=\s*(\"[^\"]*\"|'[^']*')", re.I)
HOST = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9-]*[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]*[A-Za-z0-9])?)*$")


def blank(match):
    """The match replaced by spaces, its newlines kept (so line numbers stay)."""
    return re.sub(r"[^\n]", " ", match.group(0))


def strip_fences(text):
    """Lines inside fenced code blocks (and the fences) blanked; returns the lines."""
    out, fence = [], None
    for line in text.split("\n"):
        m = FENCE.match(line)
        if fence is None and m:
            fence = m.group(1)
            out.append("")
        elif fence is not None:
            stripped = line.strip()
            if stripped.startswith(fence[0] * len(fence)) and set(stripped) == {fence[0]}:
                fence = None
            out.append("")
        else:
            out.append(line)
    return out


def prose(text):
    """The file with code blocks, HTML comments and inline code blanked, newlines kept."""
    text = "\n".join(strip_fences(text))
    text = re.sub(r"<!--[\s\S]*?-->", blank, text)
    # inline code: a run of backticks to the same run, not across a blank line
    return re.sub(r"(`+)(?:(?!\n[ \t]*\n)[\s\S])*?[^`]\1(?!`)", blank, text)


def slug(heading):
    """GitHub's heading anchor (github-slugger): markup dropped, lower-case, punctuation
    except hyphens and underscores dropped, spaces to hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # links and images: their text
    text = re.sub(r"<[^>]+>", "", text)                      # inline HTML
    text = text.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)                     # backticks, em dashes, ...
    return text.replace(" ", "-")


def anchors(text):
    """Every anchor a Markdown file defines: heading slugs (duplicates -1, -2, ...) and
    HTML id/name attributes."""
    seen, found = {}, set()

    def add(s):
        if s in seen:
            while True:
                seen[s] += 1
                candidate = f"{s}-{seen[s]}"
                if candidate not in seen:
                    s = candidate
                    break
        seen[s] = 0
        found.add(s)

    lines = strip_fences(text)
    previous = ""
    for line in lines:
        m = ATX.match(line)
        if m:
            add(slug(m.group(2) or ""))
            previous = ""
            continue
        m = SETEXT.match(line)
        if m and previous.strip() and not ATX.match(previous) and not previous.lstrip().startswith(("|", "-", "*", ">")):
            add(slug(previous))
            previous = ""
            continue
        previous = line
    for m in HTML_ID.finditer(text):
        found.add(m.group(1)[1:-1])
    return found


def inline_targets(text):
    """(offset, target) of every inline link and image: ](target) or ](target "title")."""
    i = 0
    while True:
        i = text.find("](", i)
        if i < 0:
            return
        j, depth = i + 2, 0
        while j < len(text) and text[j] not in "\n":
            c = text[j]
            if c == "\\":
                j += 2
                continue
            if c == "(":
                depth += 1
            elif c == ")":
                if depth == 0:
                    break
                depth -= 1
            j += 1
        if j < len(text) and text[j] == ")":
            inner = text[i + 2:j].strip()
            if inner.startswith("<") and ">" in inner:
                target = inner[1:inner.index(">")]
            else:
                target = inner.split()[0] if inner.split() else ""
            yield i + 2, target
        i += 2


def repository_files(root):
    """The files of the repository: git's tracked and not-ignored files where root is a work
    tree, else None (every existing file counts)."""
    try:
        out = subprocess.run(["git", "-C", root, "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                             capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    files = {os.path.normpath(p) for p in out.decode("utf-8", "surrogateescape").split("\0") if p}
    return {f for f in files if os.path.lexists(os.path.join(root, f))}


class Checker:
    def __init__(self, root):
        self.root = os.path.realpath(root)
        self.files = repository_files(self.root)
        self.dirs = None
        if self.files is not None:
            self.dirs = {""}
            for f in self.files:
                d = os.path.dirname(f)
                while d not in self.dirs:
                    self.dirs.add(d)
                    d = os.path.dirname(d)
        self.anchor_cache = {}

    def in_repository(self, rel):
        """'' when rel (relative to root, normalised) is a file or directory of the repository,
        else the reason."""
        full = os.path.join(self.root, rel)
        if not os.path.exists(full):
            return "no such file or directory"
        if self.files is None:
            return ""
        if rel in self.files or rel in self.dirs or rel == ".":
            return ""
        return "not in the repository (ignored or untracked)"

    def file_anchors(self, path):
        if path not in self.anchor_cache:
            with open(path, encoding="utf-8") as f:
                self.anchor_cache[path] = anchors(f.read())
        return self.anchor_cache[path]

    def check(self, source, target):
        """'' when target, written in the file source, resolves; else the reason."""
        if not target:
            return "empty target"
        scheme = re.match(r"^([A-Za-z][A-Za-z0-9+.-]*):", target)
        if scheme:
            return self.check_external(target, scheme.group(1).lower())
        if target.startswith("//"):
            return "protocol-relative URL"
        path, _, anchor = target.partition("#")
        path = urllib.parse.unquote(path.split("?", 1)[0])
        if not path:
            full = source
        else:
            base = self.root if path.startswith("/") else os.path.dirname(source)
            full = os.path.normpath(os.path.join(base, path.lstrip("/")))
        real = os.path.realpath(full)
        if os.path.commonpath([real, self.root]) != self.root:
            return "outside the repository"
        rel = os.path.relpath(full, self.root)
        if os.path.commonpath([os.path.abspath(full), self.root]) != self.root or rel.startswith(".."):
            return "outside the repository"
        reason = self.in_repository(rel)
        if reason:
            return reason
        if anchor:
            anchor = urllib.parse.unquote(anchor)
            md = full
            if os.path.isdir(full):
                md = os.path.join(full, "README.md")
                if not os.path.isfile(md):
                    return f"#{anchor} on a directory without README.md"
            if not md.lower().endswith((".md", ".markdown")):
                return ""
            if anchor not in self.file_anchors(md):
                return f"no heading #{anchor} in {os.path.relpath(md, self.root)}"
        return ""

    @staticmethod
    def check_external(target, scheme):
        if scheme in ("http", "https"):
            try:
                parts = urllib.parse.urlsplit(target)
                host, port = parts.hostname, parts.port  # port raises on a bad one
            except ValueError as e:
                return f"malformed URL: {e}"
            if not target.lower().startswith(scheme + "://") or not host:
                return "malformed URL: no host"
            if not HOST.match(host) or any(c.isspace() for c in target):
                return "malformed URL: bad host or whitespace"
            return ""
        if scheme == "mailto":
            address = target[len("mailto:"):].split("?", 1)[0]
            if re.fullmatch(r"[^@\s]+@[^@\s]+\.[^@\s]+", address):
                return ""
            return "malformed mailto address"
        return f"unsupported scheme {scheme}:"


SKIP_DIRS = {".git", ".venv", "node_modules", "results", "out", "__pycache__"}


def markdown_files(root):
    """README.md, docs/ and every other Markdown file of the project (models/, data/, ...), not
    build folders, the virtual environment or installed packages."""
    files = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if d not in SKIP_DIRS and not d.startswith("build"))
        files += [os.path.join(dirpath, f) for f in sorted(filenames) if f.endswith(".md")]
    return files


def main(argv):
    root = argv[1] if len(argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    if not os.path.isdir(root):
        print(f"docs_links_test: no directory {root}", file=sys.stderr)
        return 2
    checker = Checker(root)
    count, broken = 0, []
    for md in markdown_files(checker.root):
        with open(md, encoding="utf-8") as f:
            raw = f.read()
        text = prose(raw)
        found = list(inline_targets(text))
        found += [(m.start(2), m.group(2).strip("<>")) for m in REFDEF.finditer(text)]
        found += [(m.start(1), m.group(1)[1:-1]) for m in HTML_ATTR.finditer(text)]
        for offset, target in sorted(found):
            count += 1
            reason = checker.check(md, target)
            if reason:
                line = text.count("\n", 0, offset) + 1  # prose() keeps every newline
                broken.append(f"{os.path.relpath(md, checker.root)}:{line}: broken link {target} ({reason})")
    if not count and not markdown_files(checker.root):
        print(f"docs_links_test: no README.md or docs/ under {root}", file=sys.stderr)
        return 2
    for b in broken:
        print(b)
    if broken:
        return 1
    print(f"ok {count} links")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
