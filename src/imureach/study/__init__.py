"""The paper's study in one command: ``imureach reproduce``."""
