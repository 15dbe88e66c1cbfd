"""A report as a list of blocks, rendered to markdown and to one self-contained HTML file.

Blocks: headings, paragraphs, tables and figures (PNG files). The markdown links the figures by
their path relative to the report; the HTML embeds them as base64 ``data:`` URIs, so it opens from
disk with no network and no other file. Text is plain (``code`` in backquotes becomes <code>).
"""
from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Report"]


@dataclass
class _Block:
    kind: str                       # "h", "p", "table", "figure"
    text: str = ""
    level: int = 2
    head: list[str] = field(default_factory=list)
    rows: list[list[str]] = field(default_factory=list)
    path: Path | None = None        # figure file


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _inline_html(text: str) -> str:
    """Escape, then `code` -> <code>code</code> and **bold** -> <b>bold</b>."""
    t = html.escape(str(text))
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)


_CSS = """
body { font-family: sans-serif; max-width: 1100px; margin: 1em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.45em; text-align: left; vertical-align: top; }
th { background: #eee; }
figure { margin: 1em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
code { background: #f4f4f4; padding: 0 0.2em; }
"""


class Report:
    """Collects blocks; :meth:`markdown` and :meth:`html` render them."""

    def __init__(self, title: str):
        self.title = title
        self.blocks: list[_Block] = []

    def heading(self, text: str, level: int = 2) -> None:
        self.blocks.append(_Block("h", text, level))

    def para(self, text: str) -> None:
        self.blocks.append(_Block("p", text))

    def table(self, head: list[str], rows: list[list[object]]) -> None:
        self.blocks.append(_Block("table", head=[str(h) for h in head],
                                  rows=[[str(c) for c in r] for r in rows]))

    def figure(self, path: Path | str, caption: str) -> None:
        self.blocks.append(_Block("figure", caption, path=Path(path)))

    @property
    def figures(self) -> list[Path]:
        return [b.path for b in self.blocks if b.kind == "figure"]

    def markdown(self, base: Path | str) -> str:
        """Markdown text; figure links relative to ``base`` (the report's directory)."""
        base = Path(base)
        out = [f"# {self.title}", ""]
        for b in self.blocks:
            if b.kind == "h":
                out += ["#" * b.level + " " + b.text, ""]
            elif b.kind == "p":
                out += [b.text, ""]
            elif b.kind == "table":
                out.append("| " + " | ".join(_md_cell(h) for h in b.head) + " |")
                out.append("|" + "---|" * len(b.head))
                out += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in b.rows]
                out.append("")
            elif b.kind == "figure":
                rel = Path(b.path).resolve().relative_to(base.resolve()) if Path(b.path).resolve().is_relative_to(
                    base.resolve()) else Path(b.path)
                out += [f"![{b.text}]({rel.as_posix()})", "", f"*{b.text}*", ""]
        return "\n".join(out).rstrip() + "\n"

    def html(self) -> str:
        """One HTML document; every figure embedded as a base64 PNG (no external resource)."""
        out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
               f"<title>{html.escape(self.title)}</title>", f"<style>{_CSS}</style></head><body>",
               f"<h1>{html.escape(self.title)}</h1>"]
        for b in self.blocks:
            if b.kind == "h":
                lv = min(max(b.level, 2), 6)
                out.append(f"<h{lv}>{_inline_html(b.text)}</h{lv}>")
            elif b.kind == "p":
                out.append(f"<p>{_inline_html(b.text)}</p>")
            elif b.kind == "table":
                out.append("<table><thead><tr>" + "".join(f"<th>{_inline_html(h)}</th>" for h in b.head)
                           + "</tr></thead><tbody>")
                out += ["<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in r) + "</tr>" for r in b.rows]
                out.append("</tbody></table>")
            elif b.kind == "figure":
                data = base64.b64encode(Path(b.path).read_bytes()).decode("ascii")
                out.append(f'<figure><img alt="{html.escape(b.text)}" src="data:image/png;base64,{data}">'
                           f"<figcaption>{_inline_html(b.text)}</figcaption></figure>")
        out.append("</body></html>")
        return "\n".join(out) + "\n"
