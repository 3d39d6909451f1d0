"""The catalogue: the registry as a static web site that works offline (``distillhub site``).

:func:`build_site` writes every registered dataset's page (its card as tables, preview, results beside the
task's reference scores, training curves, fidelity studies, the commands to pull, evaluate and cite it), an
index page that sorts and filters them, and the committed results tables, all from the index (``cards/``),
the files bundled or cached on this machine and a results folder (``eval/results``). :func:`serve_site`
serves a built folder on 127.0.0.1.

This is a top layer, just below the commands: it reads the registry, the cards, the references and the
project's pictures, and never imports the evaluator, the trainers, the API or the CLI. Jinja2 and
markdown-it-py are imported when a site is rendered.
"""

from __future__ import annotations

from distillhub.site.build import MARKER, SiteReport, build_site, render_site
from distillhub.site.catalogue import Catalogue, collect_catalogue
from distillhub.site.serve import HOST, serve_site, site_server

__all__ = ["HOST", "MARKER", "Catalogue", "SiteReport", "build_site", "collect_catalogue", "render_site", "serve_site",
           "site_server"]
