"""meshcat viewer of a robot, replay of a run (actual robot solid, desired robot as a ghost)
and the standalone HTML export of that replay. The server listens on 127.0.0.1 only."""

from armtrack.viz.meshcat_viewer import (
    GHOST_COLOR,
    GHOST_OPACITY,
    Viewer,
    check_html_path,
    export_html,
    html_string,
    replay_cell,
    serve_replay,
)

__all__ = [
    "GHOST_COLOR",
    "GHOST_OPACITY",
    "Viewer",
    "check_html_path",
    "export_html",
    "html_string",
    "replay_cell",
    "serve_replay",
]
