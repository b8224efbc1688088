"""Seeing results: the Meshcat viewer (:mod:`~drake_grasp.viz.viewer`: draw, browse and
animate plan results and their verification, write standalone HTML) and its command-line
options (:mod:`~drake_grasp.viz.meshcat_cli`: ``--meshcat``, ``--html``)."""

from .viewer import GraspViewer, serve, show, write_html

__all__ = ["GraspViewer", "serve", "show", "write_html"]
