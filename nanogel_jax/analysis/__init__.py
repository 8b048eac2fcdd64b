"""Pure functions of a state or of results: fracture detection, observables, statistics."""
