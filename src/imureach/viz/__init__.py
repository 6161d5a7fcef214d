"""Figures (matplotlib, rendered off-screen to PNG), one module per subject: ``dataset``,
``evaluation``, ``robot``, ``tuning``; ``figure`` holds the backend and ``save_figure``.

viz reads results (datasets, evaluations, trials, studies): the modules that compute them never
import viz; the commands and report writers that save figures do."""
