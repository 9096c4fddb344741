"""The leaderboard as a static site: ``imubench leaderboard --format html --out DIR``.

:func:`build_site` renders the board's rows (reference and local, as ``imubench leaderboard`` shows them)
with Jinja2 templates and the CSS/JS shipped in this package; figures are inline SVG. See docs/site.md.
"""

from imubench.site.render import SiteError, SiteReport, build_site

__all__ = ["SiteError", "SiteReport", "build_site"]
