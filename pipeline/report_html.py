"""The browsable report: every system's ``report.md`` in one page, ``reports/index.html``.

Markdown is rendered by markdown-it-py (CommonMark with tables; raw HTML in a report is shown as
text, not passed through). Each system's report becomes one ``<section id="<system>">``: its
headings shifted down one level (its title is an ``<h2>`` under the page's ``<h1>``) with ids
``<system>-<slug>``, and its relative image and link targets prefixed with ``<system>/`` so they
resolve from ``reports/``. The page carries its stylesheet inline and loads nothing from outside.
"""

from __future__ import annotations

import html
import re
from urllib.parse import urlsplit

from markdown_it import MarkdownIt

_SLUG_DROP = re.compile(r"[^0-9a-z]+")


def markdown_renderer() -> MarkdownIt:
    return MarkdownIt("commonmark", {"html": False}).enable("table")


def slug(text: str) -> str:
    """A heading's anchor: lower case, every run of other characters one ``-``."""
    return _SLUG_DROP.sub("-", text.lower()).strip("-") or "section"


def is_relative(target: str) -> bool:
    """A path relative to the Markdown file: no scheme, no host, not absolute, not a bare ``#anchor``."""
    parts = urlsplit(target)
    return not (parts.scheme or parts.netloc or target.startswith(("/", "#")) or not target)


def render_section(markdown: str, prefix: str, heading_shift: int = 1) -> tuple[str, list[tuple[int, str, str]]]:
    """``markdown`` as HTML whose headings are ``heading_shift`` levels lower (at most h6) with ids
    ``<prefix>-<slug>`` (unique within the section), and whose relative ``src`` / ``href`` targets
    start with ``<prefix>/``; and its headings as (level after the shift, id, text). ``prefix``
    empty: ids are bare slugs, targets unchanged."""
    md = markdown_renderer()
    tokens = md.parse(markdown)
    seen: dict[str, int] = {}
    found: list[tuple[int, str, str]] = []
    for i, token in enumerate(tokens):
        if token.type in ("heading_open", "heading_close"):
            token.tag = f"h{min(int(token.tag[1]) + heading_shift, 6)}"
            if token.type == "heading_open":
                base = slug(tokens[i + 1].content)
                anchor = f"{prefix}-{base}" if prefix else base
                seen[anchor] = seen.get(anchor, 0) + 1
                anchor = anchor if seen[anchor] == 1 else f"{anchor}-{seen[anchor]}"
                token.attrSet("id", anchor)
                found.append((int(token.tag[1]), anchor, tokens[i + 1].content.replace("`", "")))
        for child in token.children or ():
            for attr in ("src", "href"):
                target = child.attrGet(attr)
                if prefix and isinstance(target, str) and is_relative(target):
                    child.attrSet(attr, f"{prefix}/{target}")
    return md.renderer.render(tokens, md.options, {}), found


STYLE = """
:root { --ink: #1d232b; --muted: #5b6672; --line: #d5dbe1; --band: #f4f6f8; --accent: #1f5fa8; }
* { box-sizing: border-box; }
body { margin: 0; font: 15px/1.5 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: var(--ink); }
.page { display: grid; grid-template-columns: 15rem minmax(0, 1fr); }
nav { position: sticky; top: 0; align-self: start; height: 100vh; overflow: auto; padding: 1.2rem 1rem;
      border-right: 1px solid var(--line); background: var(--band); font-size: 14px; }
nav ul { list-style: none; padding-left: 0.8rem; margin: 0.2rem 0; }
nav > ul { padding-left: 0; }
nav a { color: var(--ink); text-decoration: none; }
nav a:hover { color: var(--accent); text-decoration: underline; }
main { padding: 1.5rem 2.5rem 4rem; max-width: 78rem; }
section.system { border-top: 3px solid var(--line); margin-top: 2.5rem; padding-top: 0.5rem; }
h1 { font-size: 1.8rem; margin: 0.2rem 0 0.8rem; }
h2 { font-size: 1.45rem; margin-top: 1.6rem; }
h3 { font-size: 1.15rem; margin-top: 1.4rem; }
h4 { font-size: 1rem; }
a { color: var(--accent); }
code { font: 13px ui-monospace, SFMono-Regular, Menlo, monospace; background: var(--band); padding: 0 0.2em; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 14px; display: block; overflow-x: auto; }
th, td { border: 1px solid var(--line); padding: 0.25rem 0.55rem; text-align: left; vertical-align: top; }
th { background: var(--band); }
tbody tr:nth-child(even) { background: #fafbfc; }
p:has(> img) { display: flex; flex-wrap: wrap; gap: 0.6rem; align-items: flex-start; }
p > img { flex: 1 1 20rem; min-width: 0; max-width: 100%; height: auto; border: 1px solid var(--line); }
p:has(> em:first-child) { color: var(--muted); font-size: 14px; }
.links { color: var(--muted); }
"""


def page(title: str, contents: list[tuple[str, str, list[tuple[str, str]]]], body: str) -> str:
    """The whole page: ``contents`` is [(anchor, label, [(anchor, label) of its subsections])]."""
    items = []
    for anchor, label, subsections in contents:
        sub = "".join(f'<li><a href="#{a}">{html.escape(text)}</a></li>' for a, text in subsections)
        items.append(f'<li><a href="#{anchor}">{html.escape(label)}</a>' + (f"<ul>{sub}</ul>" if sub else "") + "</li>")
    return ("<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<div class=\"page\">\n"
            f"<nav><strong>Contents</strong><ul>{''.join(items)}</ul></nav>\n"
            f"<main>\n{body}</main>\n</div>\n</body>\n</html>\n")
