"""Figures (matplotlib, rendered off-screen to PNG), one module per subject: ``dataset``,
``evaluation``, ``robot``, ``tuning``; ``figure`` holds the backend and ``save_figure``.

viz reads results (datasets, evaluations, trials, studies); nothing it draws from imports viz."""
