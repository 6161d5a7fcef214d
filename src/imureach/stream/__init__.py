"""Real time: samples from a device or a recording, through the streaming predictor, to sinks."""
