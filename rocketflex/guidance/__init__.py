"""The guidance program the plant is flown against: the nominal point-mass ascent."""
