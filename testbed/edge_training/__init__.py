"""Training and evaluation of the edge detector: simulated data, PiDiNet training, ODS/OIS
scoring, and agreement with the official implementation's outputs."""
