"""Opening a run's recording: in Rerun's native viewer on this machine's display (``native.py``), or served with
Rerun's web viewer to a browser over one HTTP port (``web.py``, ``nlmpc-mj view --web``)."""
